#pragma once
/// \file lights.h
/// Lamps: sun, point, spot, area and emissive polygons, integrated with soft shadows and no noise.
///
/// A lamp with an extent covers a convex region of the sphere of directions around the shade point:
/// a cap (a sun with an angle, a sphere lamp, the disk Cycles uses for a point lamp with soft
/// falloff), the cone over a rectangle, an ellipse or a polygon, cut by the hemisphere of the normal
/// and by a spot's cone or an area lamp's spread. Each region is integrated on its own lines, in a
/// frame centred on it (gnomonic coordinates, so great circles are straight lines, conics are
/// conics and the region is convex): exact in y along each line (closed forms for a constant
/// radiance, Gauss-Legendre for a spot's blend or a spread), Gauss-Legendre in x between the
/// region's corners. Visibility comes from the shade point's contour edges:
///
/// - Only what lies between the point and the lamp occludes it (Cycles' shadow rays stop at the
///   lamp). Every lamp with a finite distance has a clipping plane: the lamp's own plane (area
///   lamps, polygons, the soft-falloff disk) or the plane of the circle along which the point sees
///   a sphere lamp's outline (exact for any occluder outside the lamp's ball). Contour edges are
///   cut at that plane, and where a face crosses it the depth complexity changes by one (face
///   crossings are only searched among the faces that reach the lamp itself).
/// - The depth complexity W' (faces in front of the clipping plane) is anchored by one ray to a
///   point A inside the region, and carried along straight paths that stay inside the convex
///   region: from A to the middle of each line's chord, then up and down the chord.
///
/// A lamp with no extent is one exact (bounded) shadow ray. Large regions (a lamp close to the
/// point) are split into spherical triangles of at most kMaxPieceAngle each, so every piece stays
/// well inside its gnomonic plane.
///
/// Every edge the integration may cross lies in one of the pieces' bounding cones (KeepCone), which
/// LampEdgeFilter selects from a cluster's contour candidates for the lamps.

#include <cstdint>
#include <vector>

#include "dual_bvh.h"
#include "scene.h"
#include "sh_lamps.h"
#include "vec.h"

namespace sb {

/// A lamp in the core's normalised coordinates (see sb_light in silhouette.h for the meaning of
/// every field; LightIntegrator converts from world space).
struct Light {
    enum class Kind { Distant, Sphere, Disk, Rectangle, Ellipse, Polygon };
    Kind kind = Kind::Distant;
    bool cast_shadow = true;
    bool two_sided = false;               ///< Polygon: emits on both sides
    double radiance[3] = {0, 0, 0};       ///< over the region; a lamp with no extent: its integral
    Vec3 position;                        ///< Sphere, Disk, Rectangle, Ellipse: centre
    Vec3 direction;                       ///< Distant: towards the lamp; Rectangle, Ellipse: emitting normal
    Vec3 axis_u, axis_v;                  ///< Rectangle, Ellipse: half extents (orthogonal)
    double radius = 0;                    ///< Sphere, Disk: radius; Distant: angular radius (radians)
    bool spot = false;                    ///< attenuated by a spot cone
    Frame spot_rows;                      ///< directions -> spot frame (z along the axis; any linear map)
    double spot_cos_half = 0;             ///< cone: z / |v| >= spot_cos_half
    double spot_smooth = 0;               ///< blend: smoothstep((z / |v| - cos_half) * smooth); <= 0: none
    bool spread = false;                  ///< Rectangle, Ellipse: attenuated by the spread
    double spread_tan_half = 0;           ///< 0: a collimated beam (a delta direction)
    double spread_normalisation = 0;      ///< attenuation max((tan_half - tan angle) * normalisation, 0)
    std::vector<Vec3> vertices;           ///< Polygon: convex, planar
    std::vector<uint32_t> crossing_faces; ///< faces that may cross the lamp's clipping plane inside it
};

/// Lamp work counters of one shade point.
struct LightStats {
    int32_t rays = 0;      ///< shadow and anchoring rays
    int32_t pieces = 0;    ///< region pieces integrated
    int32_t features = 0;  ///< clipped contour and face-crossing segments inside the pieces
};

/// Per-thread working memory of LightIntegrator (opaque to callers).
struct LightScratch {
    struct Constraint;
    struct Piece;
    struct Line;
    struct Feature;
    struct Crossing;
    std::vector<Constraint> constraints;
    std::vector<Piece> pieces;
    std::vector<Line> lines;
    std::vector<Feature> features;
    std::vector<Crossing> crossings;
    std::vector<KeepCone> keep_cones;
    std::vector<Vec3> polygon, clipped;
    std::vector<double> breaks, ends;
    std::vector<int32_t> link_change, middle_depth;
    ShLampSums sh;                 ///< a piece's SH bands beyond 1
    std::vector<double> sh_piece;  ///< their world-axis values
    LightScratch();
    ~LightScratch();
    LightScratch(LightScratch&&) noexcept;
    LightScratch& operator=(LightScratch&&) noexcept;
};

/// Where a lamp that casts soft shadows lies, for the cluster-level edge filter: a ball holding
/// its emitting shape, or (a sun) a cone of directions around its direction.
struct LampShaft {
    bool directional = false;
    Vec3 centre;            ///< the ball's centre, or the sun's unit direction
    double radius = 0;      ///< the ball's radius
    double tan_angle = 0;   ///< the sun's angular radius by its tangent; infinite beyond 89 degrees
};

/// The contour-edge candidates of a cluster of points that may shadow a lamp: first (once per
/// cluster) those whose bounding ball meets the shaft from the cluster's bounding ball to some
/// lamp (the convex hull of the two balls, inside a capsule; or for a sun the cone of its
/// directions widened by the cluster's ball), then at each point those that are contour edges of
/// the point and whose bounding ball reaches into a cone of its lamp pieces. Both tests are
/// conservative: an edge they drop crosses no lamp region seen from any of the points.
class LampEdgeFilter {
public:
    /// The candidates (which must outlive every select() call) for points within `radius` of
    /// `centre` (normalised coordinates).
    void assign(const ContourCandidates& candidates, const std::vector<LampShaft>& shafts, Vec3 centre,
                double radius);

    /// Appends to `out` the contour edges of p (one of the cluster's points, normalised
    /// coordinates) among the kept candidates that may reach into one of the cones, with their
    /// depth changes at p (exactly as Mesh's depth_change); then the cluster's non-manifold
    /// candidates are for the caller.
    void select(Vec3 p, const std::vector<KeepCone>& cones, std::vector<ContourEdge>& out) const;

private:
    struct Kept {
        Vec3 middle;    ///< of the edge
        double radius;  ///< half its length, widened by a relative 1e-9
    };
    std::vector<const ContourEdge*> resolved_;
    std::vector<const UnresolvedEdge*> unresolved_;
    std::vector<Kept> resolved_balls_, unresolved_balls_;
};

/// Radiance moments of the lamps at a point: per channel (integral of L V H, of L V H omega), as
/// the environment's (kRadianceMoments), in world axes.
constexpr int kLightMoments = 12;

/// Integrates the lamps of a scene at shade points. Immutable; serves any number of threads.
class LightIntegrator {
public:
    /// `lights` in world space; `lines` is the number of x-lines of each region piece; `sh_bands`
    /// (> 2) adds the SH bands [2, sh_bands) to integrate()'s results.
    LightIntegrator(const Scene& scene, std::vector<Light> lights, int lines, int sh_bands = 2);

    /// Number of lamps.
    size_t size() const { return lights_.size(); }

    /// Step 0 of a point (normalised coordinates, unit normal): the region pieces of every lamp
    /// the point may see, and the cones the contour search must keep (s.keep_cones).
    void prepare(Vec3 p, Vec3 n, LightScratch& s) const;

    /// Whether some lamp has an extent and casts shadows (else no point needs contour edges).
    bool casts_soft_shadows() const { return !shafts_.empty(); }

    /// Where the lamps that cast soft shadows lie (see LampEdgeFilter).
    const std::vector<LampShaft>& shafts() const { return shafts_; }

    /// Whether the prepared point needs contour edges at all (some region piece casts shadows).
    bool needs_contours(const LightScratch& s) const;

    /// Adds the lamps' radiance moments at p to out (kLightMoments values, world axes), given the
    /// point's contour edges (a superset of those reaching into s.keep_cones); and where sh_out is
    /// not null (sh_bands > 2) the bands [2, sh_bands) of the same integrals, per channel
    /// (3 x sh_count(2, sh_bands) values, world axes).
    void integrate(Vec3 p, Vec3 n, const std::vector<ContourEdge>& contours, LightScratch& s, double out[],
                   LightStats& stats, double* sh_out = nullptr) const;

private:
    void add_pieces(int light, Vec3 p, Vec3 n, LightScratch& s) const;
    void integrate_piece(int piece, Vec3 p, const std::vector<ContourEdge>& contours, LightScratch& s,
                         double moments[4], LightStats& stats, ShLampSums* sh) const;
    void add_delta(const Light& light, Vec3 p, Vec3 n, double out[], LightStats& stats, double* sh_out) const;

    const Scene& scene_;
    std::vector<Light> lights_;
    int lines_;
    std::vector<LampShaft> shafts_;
    std::vector<std::vector<double>> gauss_nodes_, gauss_weights_;  // index n: the n-point rule on [-1, 1]
    int sh_bands_ = 2;
    LatitudeIntegrals sh_integrals_;  // for sh_bands_ > 2
};

/// The n-point Gauss-Legendre rule on [-1, 1] (Newton's method on the Legendre polynomial).
void gauss_legendre(int n, std::vector<double>& nodes, std::vector<double>& weights);

}  // namespace sb
