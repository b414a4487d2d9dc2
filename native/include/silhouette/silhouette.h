/* Silhouette Bake core: C ABI.
 *
 * Opaque handles with create/destroy pairs. No function throws: each reports failure through its
 * sb_status out-parameter (code != SB_OK, message set) and returns NULL / a negative value. Handles
 * carry no hidden global state; a scene and an integrator are immutable after creation and may be
 * used from several threads at once. A pool runs one call at a time.
 */
#ifndef SILHOUETTE_H
#define SILHOUETTE_H

#include <stdint.h>

#if defined(_WIN32)
#define SB_API __declspec(dllexport)
#else
#define SB_API __attribute__((visibility("default")))
#endif

#ifdef __cplusplus
extern "C" {
#endif

/// Result codes of sb_status.code.
enum { SB_OK = 0, SB_INVALID_ARGUMENT = 1, SB_OUT_OF_MEMORY = 2, SB_INTERNAL_ERROR = 3 };

/// Outcome of a call: code and a message for the user.
typedef struct sb_status {
    int32_t code;
    char message[1024];
} sb_status;

typedef struct sb_scene sb_scene;             ///< occluder mesh with its BVHs
typedef struct sb_pool sb_pool;               ///< worker threads
typedef struct sb_integrator sb_integrator;   ///< per-resolution (and per-environment) tables

/// What a scene build kept and dropped.
typedef struct sb_scene_info {
    int64_t input_vertices, input_faces;
    int64_t welded_vertices, faces, degenerate_faces;
    int64_t edges, dual_edges, boundary_edges, nonmanifold_edges, miswound_edges;
    int64_t dual_bvh_nodes, ray_bvh_nodes;
    double centre[3];
    double scale;
} sb_scene_info;

/// Number of int32 work counters per point written by sb_integrate (see integrator.h PointStats).
#define SB_POINT_STATS_FIELDS 10
/// Number of radiance moments per point (3 channels x (integral of L, of L omega)).
#define SB_RADIANCE_MOMENTS 12

/// Number of lamp radiance moments per point (laid out as the radiance moments).
#define SB_LIGHT_MOMENTS 12

/// Most SH bands an integrator computes (sb_integrator_create_lit's sh_bands: bands l = 0 .. 15).
#define SB_MAX_SH_BANDS 16

/// Version of this binary interface: raised whenever a function, struct or array layout changes,
/// so a binding can refuse a library built from other sources.
#define SB_ABI_VERSION 12

/// Kinds of lamp (sb_light.kind). Each covers a region of the sphere of directions around a shade
/// point, or (with no extent) a single direction:
/// DISTANT: a cap of angular radius `radius` around `direction` (towards the lamp);
/// SPHERE: a ball of `radius` at `position`; DISK: a disk of `radius` at `position` that always
/// faces the shade point (Cycles' point lamp with soft falloff); RECTANGLE, ELLIPSE: centre
/// `position`, half extents `axis_u`, `axis_v` (orthogonal), emitting towards `direction`;
/// POLYGON: convex planar vertices, emitting along the normal of their winding (counter-clockwise
/// seen from the lit side), or on both sides with SB_LIGHT_TWO_SIDED.
enum { SB_LIGHT_DISTANT = 0, SB_LIGHT_SPHERE = 1, SB_LIGHT_DISK = 2, SB_LIGHT_RECTANGLE = 3, SB_LIGHT_ELLIPSE = 4,
       SB_LIGHT_POLYGON = 5 };
/// Flags of sb_light.flags.
enum { SB_LIGHT_CAST_SHADOW = 1, SB_LIGHT_TWO_SIDED = 2, SB_LIGHT_SPOT = 4, SB_LIGHT_SPREAD = 8 };

/// A lamp, in world space.
typedef struct sb_light {
    int32_t kind;               /* SB_LIGHT_* */
    int32_t flags;              /* SB_LIGHT_CAST_SHADOW | ... */
    double radiance[3];         /* linear RGB radiance over the region (W m^-2 sr^-1); with no extent its
                                   integral: DISTANT, radius 0: irradiance at normal incidence (W m^-2);
                                   SPHERE/DISK, radius 0: intensity (W sr^-1); RECTANGLE/ELLIPSE with a
                                   spread of tangent 0 (collimated): irradiance across the beam */
    double position[3];
    double direction[3];
    double axis_u[3], axis_v[3];
    double radius;              /* SPHERE/DISK: radius; DISTANT: angular radius in radians, at most pi/2 */
    double spot_rows[9];        /* SPOT: rows of a linear map of directions into the spot's frame, whose +z
                                   is the direction from a lit point back to the lamp */
    double spot_cos_half;       /* SPOT: lit where z / |v| > spot_cos_half (v: the mapped direction) */
    double spot_smooth;         /* SPOT: attenuation smoothstep((z / |v| - cos_half) * smooth); <= 0: none */
    double spread_tan_half;     /* SPREAD: tan of half the spread angle (0: collimated) */
    double spread_normalisation;/* SPREAD: attenuation max((tan_half - tan a) * normalisation, 0), a the
                                   angle between the emitting normal and the light's path */
    int64_t first_vertex;       /* POLYGON: its vertices in the lamp vertex array */
    int64_t vertex_count;
} sb_light;

/// Version string of the library.
SB_API const char* sb_version(void);
/// SB_ABI_VERSION of the library.
SB_API int32_t sb_abi_version(void);

/// Builds a scene from world-space vertices (vertex_count x 3) and triangles (triangle_count x 3) on
/// `threads` threads (0: all cores). The scene does not depend on the thread count.
SB_API sb_scene* sb_scene_create(const double* vertices, int64_t vertex_count, const int64_t* triangles,
                                 int64_t triangle_count, int32_t threads, sb_status* status);
/// Frees a scene (NULL is allowed). Integrators made from it must be destroyed first.
SB_API void sb_scene_destroy(sb_scene* scene);
/// Fills `info`; returns 0 or -1.
SB_API int32_t sb_scene_get_info(const sb_scene* scene, sb_scene_info* info, sb_status* status);

/// Contour edges of `point` (world space). With a non-NULL `normal`, edges entirely below the
/// tangent plane may be left out. With a finite `max_distance` > 0 (world units; INFINITY: none),
/// exactly the edges that come within that distance of the point are kept. Writes up to
/// `capacity` edges as pairs of input vertex indices (the lowest index at each welded position)
/// and their depth changes; returns the total count (call again with a larger capacity if it
/// exceeds it), or -1.
SB_API int64_t sb_scene_contour_edges(const sb_scene* scene, const double point[3], const double normal[3],
                                      int32_t brute_force, double max_distance, int64_t* edge_vertices,
                                      int32_t* depth_changes, int64_t capacity, sb_status* status);

/// Number of faces crossed by the ray origin + t * direction, 0 < t <= t_max (world space; t_max
/// INFINITY: unlimited); sets *ambiguous when the ray passes within rounding of an edge or vertex,
/// or meets a face within rounding of t_max. Returns -1 on error.
SB_API int64_t sb_scene_count_ray_crossings(const sb_scene* scene, const double origin[3], const double direction[3],
                                            double t_max, int32_t* ambiguous, sb_status* status);

/// Casts `count` rays origin + t * direction (world space, count x 3 each; directions need not be
/// unit length) to the closest face each one hits from either side with 0 <= t <= max_distance
/// (max_distance <= 0 or infinite: unbounded), t measured along the unit direction in world
/// units. Writes per ray the input triangle index hit (-1: none; degenerate input triangles are
/// never hit), t (0 for none) and the weights of that triangle's corners 0, 1, 2 at the hit
/// (count x 3; zeros for none). Runs on `pool`. Returns the number of rays that hit, or -1.
SB_API int64_t sb_scene_closest_hits(const sb_scene* scene, sb_pool* pool, int64_t count, const double* origins,
                                     const double* directions, double max_distance, int64_t* triangles_out,
                                     double* distances_out, double* barycentrics_out, sb_status* status);

/// For `count` shade points lifted off their faces by the shadow terminator offset (`points`) and the
/// points on their faces they were lifted from (`surface_points`; world space, count x 3 each),
/// writes the points to integrate from (points_out, count x 3; may alias `points`): each point,
/// unless a face other than those touching its surface point lies between the two; then the point
/// halfway to the first such face, or the surface point itself where another surface touches it
/// (surface_point.h, clear_lift). Runs on `pool`. Returns the number of points moved, or -1.
SB_API int64_t sb_scene_clear_lifts(const sb_scene* scene, sb_pool* pool, int64_t count, const double* surface_points,
                                    const double* points, double* points_out, sb_status* status);

/// Starts a pool of `threads` threads (<= 0: one per core).
SB_API sb_pool* sb_pool_create(int32_t threads, sb_status* status);
/// Stops and frees a pool (NULL is allowed).
SB_API void sb_pool_destroy(sb_pool* pool);
/// Number of threads of a pool.
SB_API int32_t sb_pool_size(const sb_pool* pool);

/// Prepares integration at `resolution` isolines (2 .. 8192). `environment` is NULL (uniform world)
/// or an equirectangular RGB float map, env_height x env_width x 3, row 0 up (+Z), centre column
/// along +X, column index growing with decreasing azimuth (Blender's Environment Texture layout);
/// its tables are built here, on `pool`, so the map may be freed afterwards. `max_distance` (> 0,
/// world units; INFINITY: unbounded): occluders farther than that along a direction do not count;
/// finite only with a NULL environment (the geometry moments are then bounded: AO, bent normal).
SB_API sb_integrator* sb_integrator_create(const sb_scene* scene, int32_t resolution, const float* environment,
                                           int32_t env_height, int32_t env_width, int32_t brute_force_contours,
                                           double max_distance, sb_pool* pool, sb_status* status);
/// As sb_integrator_create (unbounded: max_distance INFINITY), with lamps: `lights` (light_count,
/// may be 0) and the vertices of their polygons (light_vertex_count x 3, world space). Lamps light
/// the radiance moments, which are unbounded. With integrate_world 0 the world's integral is
/// skipped (a black world and no AO): geometry_out stays zero and only the lamps are integrated.
/// light_lines: lines per lamp region piece (0: K / 2 in [16, 256]). sh_bands (2 .. SB_MAX_SH_BANDS):
/// the real SH bands l = 0 .. sh_bands-1 that sb_integrate_sh writes (2: only the moments; more adds
/// the bands [2, sh_bands), exact along each isoline like the moments).
SB_API sb_integrator* sb_integrator_create_lit(const sb_scene* scene, int32_t resolution, const float* environment,
                                               int32_t env_height, int32_t env_width, int32_t brute_force_contours,
                                               const sb_light* lights, int64_t light_count,
                                               const double* light_vertices, int64_t light_vertex_count,
                                               int32_t integrate_world, int32_t light_lines, int32_t sh_bands,
                                               sb_pool* pool, sb_status* status);
/// Frees an integrator (NULL is allowed).
SB_API void sb_integrator_destroy(sb_integrator* integrator);

/// Integrates at `count` points with normals (world space, count x 3 each). Writes geometry_out
/// (count x 4: integral of V H d omega, integral of V H omega d omega in world axes), radiance_out
/// (count x 12, textured integrators only; may be NULL) and stats_out (count x SB_POINT_STATS_FIELDS;
/// may be NULL). Returns 0 or -1.
SB_API int32_t sb_integrate(const sb_integrator* integrator, sb_pool* pool, int64_t count, const double* points,
                            const double* normals, double* geometry_out, double* radiance_out, int32_t* stats_out,
                            sb_status* status);

/// As sb_integrate, and lights_out (count x SB_LIGHT_MOMENTS, may be NULL): per point and channel
/// the integral of L V H and of L V H omega over the lamps (world axes). Zero without lamps.
SB_API int32_t sb_integrate_lit(const sb_integrator* integrator, sb_pool* pool, int64_t count, const double* points,
                                const double* normals, double* geometry_out, double* radiance_out, double* lights_out,
                                int32_t* stats_out, sb_status* status);

/// As sb_integrate_lit, and for an integrator of sh_bands B > 2 the real SH bands [2, B) of the
/// same integrals, S = B * B - 4 values each, world axes, Sloan's order (index l (l + 1) + m - 4):
/// sh_geometry_out (count x S: integral of V H Y_lm), sh_radiance_out (count x 3 x S, per channel,
/// textured integrators only) and sh_lights_out (count x 3 x S, the lamps'); each may be NULL.
SB_API int32_t sb_integrate_sh(const sb_integrator* integrator, sb_pool* pool, int64_t count, const double* points,
                               const double* normals, double* geometry_out, double* radiance_out, double* lights_out,
                               double* sh_geometry_out, double* sh_radiance_out, double* sh_lights_out,
                               int32_t* stats_out, sb_status* status);

/// As sb_integrate_sh, with the exact strip rule when exact_moments_out (count x 4) is not NULL
/// (an integrator without an environment map, unbounded; else an error): a strip of the u-isolines
/// that a contour cuts is integrated exactly in u too (split at the contours' events and summed
/// with Gauss-Legendre, exact_strips.h), not as (exact strip) x (share of its centre isoline).
/// exact_moments_out then gets that rule's bands 0 and 1 as moments (integral of V H, of V H omega,
/// world axes) and sh_geometry_out its bands [2, B); geometry_out, radiance_out and lights_out stay
/// exactly what sb_integrate_sh writes (the default rule, bit for bit). NULL: sb_integrate_sh.
/// contact_out (count, may be NULL) gets each point's contact flag, what stats_out's moved_off_face
/// holds (0: no face touches it; 1: moved off its face(s) towards its normal; 2: two surfaces meet
/// there, fully occluded), without the work counters' cost (stats_out makes the search count every
/// contour edge); the other outputs do not depend on either.
SB_API int32_t sb_integrate_exact(const sb_integrator* integrator, sb_pool* pool, int64_t count, const double* points,
                                  const double* normals, double* geometry_out, double* radiance_out,
                                  double* lights_out, double* sh_geometry_out, double* sh_radiance_out,
                                  double* sh_lights_out, double* exact_moments_out, int32_t* contact_out,
                                  int32_t* stats_out, sb_status* status);

/// The walk of Blender's Adjacent Faces bake margin over a UV image of width x height texels
/// (row-major): `covered` (nonzero where a texel was baked) and `owner` (its polygon, < 0 for none)
/// in; direction_out (width x height) out: for each empty texel the walk reached, the index (0-7)
/// of the step that reached it in the order (-1,0) (-1,-1) (0,-1) (1,-1) (1,0) (1,1) (0,1) (-1,1)
/// (it came from the texel minus that step), 255 elsewhere.  Blender's Dijkstra with its ties, up to
/// a distance of 2 (margin + 1) in steps of 2 (axis) and 3 (diagonal); see addon/margins.py.
/// margin in [1, 30000]. Returns 0 or -1.
SB_API int32_t sb_margin_walk(const uint8_t* covered, const int32_t* owner, int32_t width, int32_t height,
                              int32_t margin, uint8_t* direction_out, sb_status* status);

#ifdef __cplusplus
}
#endif

#endif /* SILHOUETTE_H */
