#pragma once
/// \file integrator.h
/// Per-point visibility integration (Sections 3.2-3.3): contour edges -> octant pieces ->
/// per-isoline buckets of (position along the isoline, depth change) -> sort -> sweep of the depth
/// complexity W from an exact anchor -> closed-form (or summed-area-table) integrals where W == 0.
///
/// Two frames are used:
/// - tangent frame (uniform worlds): z is the normal, the visible hemisphere is the +z diamond, edges
///   below the tangent plane are pruned and the rest clipped to it;
/// - world frame (textured environments, whose tables live in one fixed frame): both diamonds, W is
///   tracked around each closed isoline loop with every contour edge, and the hemisphere is applied
///   analytically, octant by octant.
/// Both anchor W absolutely with one watertight ray along a direction on the line v = 0 (never the
/// pole, where axis-aligned geometry would put edges), and sweep W along v = 0 to each isoline.

#include <cmath>
#include <cstdint>
#include <memory>
#include <vector>

#include "environment.h"
#include "isolines.h"
#include "lights.h"
#include "octahedral.h"
#include "scene.h"
#include "sh_environment.h"
#include "surface_point.h"
#include "thread_pool.h"

namespace sb {

/// How to integrate.
struct IntegratorSettings {
    int resolution = 256;               ///< K: number of u-isolines
    bool brute_force_contours = false;  ///< test every edge instead of searching the BVH (benchmarks)
    /// Occluders farther than this along a direction do not count (normalised units; infinite:
    /// unbounded). Tangent frame only (see distance_bound.h).
    double max_distance = INFINITY;
    bool integrate_world = true;        ///< false: lamps only (a black world, no AO); geometry stays zero
    int light_lines = 0;                ///< lines per lamp region piece; 0: from the resolution
    int sh_bands = 2;                   ///< SH bands: 2 = the moments alone; more adds bands [2, sh_bands)
};

/// Lines per lamp region piece for resolution K when not set: K / 2 in [16, 256].
int default_light_lines(int resolution);

/// Work counters for one point, in the order they are written out.
struct PointStats {
    int32_t contour_edges = 0;    ///< contour edges found (before clipping)
    int32_t nodes_visited = 0;    ///< dual BVH nodes visited
    int32_t edges_tested = 0;     ///< edges whose contour test ran
    int32_t crossings = 0;        ///< isoline crossings bucketed
    int32_t anchor_attempts = 0;  ///< anchoring rays cast (more than 1 when a ray was ambiguous)
    int32_t inconsistent = 0;     ///< 1 when no safe anchor was found or a loop did not close
    int32_t moved_off_face = 0;   ///< a SurfaceContact: 1 moved off its face(s), 2 touching two surfaces (occluded)
    int32_t cluster_points = 0;   ///< points that shared the contour search (nodes_visited is the search's)
    int32_t edges_projected = 0;  ///< contour edges given to the exact projection (the rest cannot cross an isoline)
    int32_t sphere_faces = 0;     ///< faces crossing the sphere of max_distance that added arcs
};
constexpr int kPointStatsFields = 10;

/// Integrates visibility-masked functions at shade points of one scene, for one resolution and
/// environment. Immutable after construction; one object serves any number of calls and threads.
class Integrator {
public:
    /// `environment_rgb` (height x width x 3, see EquirectMap) selects the world-frame path and may be
    /// null; its tables are built here (on `pool`), so the map need not outlive the constructor.
    /// `lights` (world space) may be empty.
    Integrator(const Scene& scene, const IntegratorSettings& settings, ThreadPool& pool,
               const float* environment_rgb, int environment_height, int environment_width,
               std::vector<Light> lights = {});
    ~Integrator();

    /// Whether radiance moments come from an environment map.
    bool textured() const { return environment_ != nullptr; }

    /// Whether occluders are bounded by a finite max_distance.
    bool bounded() const { return std::isfinite(settings_.max_distance); }

    /// The SH bands integrated (2: the moments alone).
    int sh_bands() const { return settings_.sh_bands; }

    /// For each point (world space) and normal (any length > 0):
    /// geometry_out[4i..4i+3] = (integral of V H, integral of V H omega) in world axes;
    /// radiance_out[12i..] (textured only, may be null) = per channel (integral of L V H, of L V H omega);
    /// stats_out[kPointStatsFields i..] (may be null) = PointStats fields (the search then counts
    /// every contour edge, which for a point searched alone is a second search);
    /// contact_out[i] (may be null) = its SurfaceContact, stats' moved_off_face without their cost;
    /// lights_out[12i..] (may be null) = the lamps' radiance moments, laid out as radiance_out's;
    /// sh (with sh_bands > 2): the bands [2, sh_bands) of the same integrals (sh_isolines.h);
    /// sh.exact_moments (uniform world, unbounded) turns on the exact strip rule for them and
    /// receives that rule's bands 0 and 1 (exact_strips.h).
    ///
    /// Points are visited along a Morton curve and cut into small clusters of neighbours that share
    /// one contour search; points without near neighbours are searched alone, a packet of them at
    /// a time (lone_search.h). Each point's result depends on none of this, only the time does.
    void integrate(ThreadPool& pool, int64_t count, const double* points, const double* normals,
                   double* geometry_out, double* radiance_out, int32_t* stats_out, int32_t* contact_out = nullptr,
                   double* lights_out = nullptr, const ShOutputs& sh = {}) const;

private:
    struct Scratch;
    // A shade point as integrated: off its surface, unit normal, frame.
    struct ClusterPoint {
        Vec3 p, n;
        Frame frame;
        SurfaceContact contact = SurfaceContact::Free;
        bool bounded = false;  ///< integrated within max_distance (its ball does not hold the whole mesh)
        int lone = -1;         ///< searched alone: its index in the lone search's results
    };
    // Places the points off their surfaces into scratch.cluster; writes those that touch two surfaces
    // (fully occluded) at once. Returns how many are left to integrate.
    size_t place_points(const uint32_t* indices, size_t count, const double* points, const double* normals,
                        Scratch& scratch, double* geometry_out, double* radiance_out, int32_t* stats_out) const;
    void integrate_cluster(const uint32_t* indices, size_t count, const double* points, const double* normals,
                           Scratch& scratch, double* geometry_out, double* radiance_out, int32_t* stats_out) const;
    // Points without neighbours to share a search with, up to kLonePacket: one walk of the dual BVH for
    // all of them that keeps, per point, only the contour edges that may reach its sweep.
    void integrate_lone(const uint32_t* indices, size_t count, const double* points, const double* normals,
                        Scratch& scratch, double* geometry_out, double* radiance_out, int32_t* stats_out) const;
    bool lone_search_applies() const;
    // Whether the box of a cluster of `count` points meets so many faces per point that its points
    // are better searched alone (kLoneFacesPerPoint).
    bool too_sparse_to_share(const PointBox& query, size_t count, Scratch& scratch) const;
    PointBox point_box(size_t begin, size_t end, const Scratch& scratch) const;
    bool bounded_at(Vec3 p) const;
    void integrate_part(const uint32_t* indices, size_t begin, size_t end, int level, ContourCandidates& candidates,
                        const ContourSearchStats& search, Scratch& scratch, double* geometry_out, double* radiance_out,
                        int32_t* stats_out) const;
    // Where the points [begin, end) share a frame, lets the filter leave out what is quiet at all of them.
    void leave_out_quiet_candidates(size_t begin, size_t end, Vec3 centre, Scratch& scratch) const;
    void integrate_points(const uint32_t* indices, size_t begin, size_t end, const ContourSearchStats* search,
                          Scratch& scratch, double* geometry_out, double* radiance_out, int32_t* stats_out) const;
    void gather_contours(const ClusterPoint& point, bool every_piece, Scratch& scratch, PointStats& stats) const;
    void bucket_piece(const OctantPiece& piece, int depth_change, Scratch& scratch) const;
    enum class AnchorResult { Anchored, NeedsEveryPiece, Failed };
    AnchorResult find_anchor(Vec3 p, const Frame& frame, Scratch& scratch, PointStats& stats, bool off_line,
                             double ray_limit, double& anchor_u, int& anchor_depth) const;
    void bucket_sphere_boundary(Vec3 p, const Frame& frame, Scratch& scratch, PointStats& stats) const;
    void integrate_point(const ClusterPoint& point, Scratch& scratch, double geometry[4], double* radiance,
                         PointStats& stats) const;
    void integrate_lamps(const ClusterPoint& point, Scratch& scratch, double lamps[]) const;
    // The exact strip rule (exact_strips.h) over the point's +z pieces, after its start depths.
    void integrate_exact_strips(Scratch& scratch) const;
    void clear_sh(const ShOutputs& out, int64_t point) const;  // zeroes a point's SH bands beyond 1

    const Scene& scene_;
    IntegratorSettings settings_;
    IsolineTable isolines_;
    std::vector<LinePrimitives> prim_at_zero_, prim_at_end_;  // per isoline, at t = 0 and t = w
    Frame world_frame_;
    std::unique_ptr<EnvironmentTable> environment_;
    Vec3 bounds_lo_, bounds_hi_;  // of the mesh: a ball holding them all bounds nothing
    std::vector<SpecialEdgeRun> special_runs_;  // the mesh's special edges' runs, for the lone search
    std::unique_ptr<LightIntegrator> lights_;  // null without lamps
    std::unique_ptr<ShIsolineTable> sh_;                 // null for sh_bands <= 2
    std::unique_ptr<ShEnvironmentTable> sh_environment_; // textured, with sh_
};

/// A right-handed orthonormal frame with row2 = n, rotated about n by a fixed irrational angle so
/// that axis-aligned geometry does not line up with the octant planes x = 0 and y = 0.
Frame tangent_frame(Vec3 n);

/// The fixed, generically oriented world frame of the textured path.
Frame generic_world_frame();

}  // namespace sb
