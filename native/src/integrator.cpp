#include "integrator.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdlib>
#include <functional>

#include "box.h"
#include "isoline_filter.h"
#include "distance_bound.h"
#include "exact_strips.h"
#include "octahedral.h"
#include "surface_point.h"

namespace sb {
namespace {

// Anchor candidates: u on the line v = 0, away from the pole and from simple fractions. Each is
// tried in turn until the anchoring ray is unambiguous and no contour crosses v = 0 next to it.
constexpr double kAnchorCandidates[] = {0.0123456789, -0.0234567891, 0.0345678912, -0.0456789123,
                                        0.1234567891, -0.2345678912, 0.3456789123, -0.4567891234};
constexpr double kAnchorClearance = 1e-9;

// Most halvings of a cluster's search box, and the fewest points a halved box may have (below
// that, setting the halves up costs more than the points save; measured on the models in
// ../shared/models and the demo and instanced_cluster scenes).
constexpr int kMaxHalvings = 4;
constexpr size_t kSmallestHalved = 32;
// Fewest points that share a frame for which the filter first leaves out what is quiet at all of them.
constexpr size_t kSmallestSharedFilter = 8;

// A crossing of a contour piece with an isoline, at loop parameter s (see sweep below).
struct Entry {
    double s;
    int32_t line;
    int32_t change;
};

// A crossing of a contour piece with the line v = 0 of the +z diamond. `side` breaks ties with an
// isoline at the same u: -1 when the piece leaves v = 0 towards smaller u (or straight up).
struct LineCrossing {
    double u;
    int32_t side;
    int32_t change;  // change of W when moving along v = 0 towards +u
};

// Sorts an isoline's entries by s, which lies in [0, 4w]: a handful by insertion; more are first
// spread over as many sub-ranges of [0, 4w] as there are entries (a counting sort, so each holds
// about one) and then put in order by insertion, which then moves each entry a step or two. Equal s
// may come in any order (the sweep gives them the same result).
void sort_along_loop(Entry* first, Entry* last, double loop_length, std::vector<Entry>& spare,
                     std::vector<int32_t>& counts) {
    const size_t n = size_t(last - first);
    if (n > 24) {
        const double scale = double(n) / loop_length;
        counts.assign(n + 1, 0);
        auto bucket = [&](double s) { return size_t(min_of(double(n - 1), max_of(0.0, s * scale))); };
        for (Entry* e = first; e != last; ++e) ++counts[bucket(e->s) + 1];
        for (size_t b = 0; b < n; ++b) counts[b + 1] += counts[b];
        spare.resize(n);
        for (Entry* e = first; e != last; ++e) spare[size_t(counts[bucket(e->s)]++)] = *e;
        std::copy(spare.begin(), spare.end(), first);
    }
    for (Entry* i = first + 1; i < last; ++i) {
        const Entry e = *i;
        Entry* j = i;
        for (; j > first && e.s < (j - 1)->s; --j) *j = *(j - 1);
        *j = e;
    }
}

inline bool crossing_before(const LineCrossing& c, double u) { return c.u < u || (c.u == u && c.side < 0); }

// Octant index used by the environment tables: (sy < 0) + 2 (sz < 0).
inline int octant_index(int sy, int sz) { return (sy < 0 ? 1 : 0) + (sz < 0 ? 2 : 0); }

}  // namespace

Frame tangent_frame(Vec3 n) {
    return frame_about(n, 0.5772156649015329);  // the Euler-Mascheroni constant, in radians
}

Frame generic_world_frame() {
    // Rotations about x, y and z by irrational angles.
    const double ax = 0.2718281828459045, ay = 0.5772156649015329, az = 0.9159655941772190;
    const double cx = std::cos(ax), sx = std::sin(ax), cy = std::cos(ay), sy = std::sin(ay);
    const double cz = std::cos(az), sz = std::sin(az);
    // R = Rz * Ry * Rx; rows of R map world vectors to frame coordinates.
    return {{cz * cy, cz * sy * sx - sz * cx, cz * sy * cx + sz * sx},
            {sz * cy, sz * sy * sx + cz * cx, sz * sy * cx - cz * sx},
            {-sy, cy * sx, cy * cx}};
}

struct Integrator::Scratch {
    std::vector<ClusterPoint> cluster;      // the points being integrated (no contact points)
    std::vector<uint32_t> cluster_indices;  // their indices in the call
    // Candidates of the cluster's search, and of the two halves at each level of halving.
    ContourCandidates root;
    std::vector<std::array<ContourCandidates, 2>> levels = std::vector<std::array<ContourCandidates, 2>>(kMaxHalvings);
    IsolineFilter filter;
    std::vector<ContourEdge> contours;
    std::vector<Entry> entries, sorted;
    std::vector<int32_t> line_begin;
    std::vector<LineCrossing> crossings;
    std::vector<int32_t> start_depth;
    std::vector<int32_t> fill;
    std::vector<Entry> spare_entries;   // sort_along_loop's
    std::vector<int32_t> bucket_counts;
    SurfaceScratch surface;
    std::vector<std::pair<OctantPiece, int>> upper_pieces;  // +z pieces with their depth change
    bool keep_upper_pieces = false;
    std::vector<double> gap_candidates;
    SphereBoundary sphere;  // the arcs where faces cross the sphere of max_distance
    std::vector<uint32_t> sphere_faces;
    LightScratch lights;                      // the point's lamp regions
    std::vector<ContourEdge> lamp_contours;   // its contour edges that may reach them
    LampEdgeFilter lamp_edges;                // the cluster part's candidates that may shadow a lamp
    double* lamps_out = nullptr;              // the call's lights_out
    ShOutputs sh_out;                         // the call's SH bands beyond 1 (with sh_)
    ShIsolineSums sh;                         // the point's sums of them
    double* exact_out = nullptr;              // the call's exact_moments: the exact strip rule is on
    ExactStrips exact;                        // the point's cut strips under that rule
    std::vector<NodeSegment> node_segments;
    Moments exact_moments;                    // the point's bands 0 and 1 under it (frame axes)
    bool count_contours = false;              // stats are written: count every contour edge
    int32_t* contact_out = nullptr;           // the call's contact flags (a SurfaceContact per point)
    // Points searched alone: their search, and per point what it kept and its counters.
    LoneSearchScratch lone;
    std::vector<LonePoint> lone_points;
    std::vector<uint32_t> box_faces;          // too_sparse_to_share's
    std::vector<std::vector<ContourEdge>> lone_contours = std::vector<std::vector<ContourEdge>>(kLonePacket);
    std::vector<LoneSearchStats> lone_stats = std::vector<LoneSearchStats>(kLonePacket);
};

int default_light_lines(int resolution) { return resolution / 2 < 16 ? 16 : resolution / 2 > 256 ? 256 : resolution / 2; }

Integrator::Integrator(const Scene& scene, const IntegratorSettings& settings, ThreadPool& pool,
                       const float* environment_rgb, int environment_height, int environment_width,
                       std::vector<Light> lights)
    : scene_(scene), settings_(settings), isolines_(settings.resolution), world_frame_(generic_world_frame()) {
    if (!lights.empty()) {
        const int lines = settings.light_lines > 0 ? settings.light_lines : default_light_lines(settings.resolution);
        lights_ = std::make_unique<LightIntegrator>(scene, std::move(lights), lines, settings.sh_bands);
    }
    prim_at_zero_.resize(size_t(isolines_.K));
    prim_at_end_.resize(size_t(isolines_.K));
    for (int i = 0; i < isolines_.K; ++i) {
        prim_at_zero_[i] = line_primitives(isolines_.lines[i], 0.0);
        prim_at_end_[i] = line_primitives(isolines_.lines[i], isolines_.lines[i].w);
    }
    if (environment_rgb) {
        const EquirectMap map(environment_rgb, environment_height, environment_width);
        environment_ = std::make_unique<EnvironmentTable>(isolines_, world_frame_, map, environment_width, pool);
    }
    if (settings.sh_bands > 2) {
        sh_ = std::make_unique<ShIsolineTable>(isolines_, settings.sh_bands, world_frame_);
        if (environment_) sh_environment_ = std::make_unique<ShEnvironmentTable>(*sh_, *environment_, pool);
    }
    special_runs_ = special_edge_runs(scene.mesh());
    bounds_lo_ = {INFINITY, INFINITY, INFINITY};
    bounds_hi_ = -bounds_lo_;
    for (const Vec3& x : scene.mesh().positions)
        for (int k = 0; k < 3; ++k) {
            bounds_lo_[k] = min_of(bounds_lo_[k], x[k]);
            bounds_hi_[k] = max_of(bounds_hi_[k], x[k]);
        }
}

Integrator::~Integrator() = default;

bool Integrator::bounded_at(Vec3 p) const {
    // Within max_distance (tangent frame only): unless the ball holds the whole mesh, when it
    // bounds nothing and the point is integrated as an unbounded one.
    if (environment_ != nullptr || !(settings_.max_distance < INFINITY)) return false;
    double far2 = 0.0;
    for (int k = 0; k < 3; ++k) {
        const double reach = max_of(p[k] - bounds_lo_[k], bounds_hi_[k] - p[k]);
        far2 += reach * reach;
    }
    return settings_.max_distance * settings_.max_distance < far2;
}

namespace {

// Order in which to visit the points: along a Morton curve through the scene's bounds, so that
// consecutive queries walk the same parts of the trees and find them in cache. Each point's
// result does not depend on the order, only the time does.
std::vector<uint32_t> coherent_order(const Mesh& mesh, int64_t count, const double* points) {
    std::vector<std::pair<uint64_t, uint32_t>> keyed(static_cast<size_t>(count));
    for (int64_t i = 0; i < count; ++i) {
        const Vec3 p = mesh.to_local({points[3 * i], points[3 * i + 1], points[3 * i + 2]});
        uint64_t key = 0;
        for (int k = 0; k < 3; ++k) {
            // 21 bits per axis over [-1.5, 1.5] (points outside the scene share the border cells).
            const double unit = min_of(1.0, max_of(0.0, (p[k] + 1.5) / 3.0));
            const uint64_t cell = uint64_t(unit * double((1u << 21) - 1));
            for (int bit = 0; bit < 21; ++bit) key |= ((cell >> bit) & 1u) << (3 * bit + k);
        }
        keyed[size_t(i)] = {key, uint32_t(i)};
    }
    std::sort(keyed.begin(), keyed.end());
    std::vector<uint32_t> order(static_cast<size_t>(count));
    for (size_t i = 0; i < keyed.size(); ++i) order[i] = keyed[i].second;
    return order;
}

// Points that share one contour search: consecutive along the curve, at most this many, within
// a box of at most this half extent (normalised coordinates, where the scene spans [-1, 1]), and
// without a step between neighbours along the curve of more than kClusterJump times the median
// step (so that separate patches of points are searched apart). Each search's box is then halved
// while that pays (see Integrator::integrate_part).
constexpr size_t kClusterPoints = 256;
constexpr double kClusterReach = 0.1;
constexpr double kClusterJump = 16.0;
// A point farther than this (normalised coordinates) from both its neighbours along the curve is
// searched alone: scattered points share too little of their contour sets to pay for a search of
// a box around them (measured as kLoneRatio below).
constexpr double kShareStep = 0.01;
// Fewest points of a cluster that share its search; the points of smaller ones are searched alone.
constexpr size_t kFewestShared = 8;
// A cluster whose search leaves more than this many unresolved candidates per resolved one has its
// points searched alone: they lie too far apart, for the mesh's density, to share much (measured
// on the models in ../shared/models at texel spacings of 1024^2 to 16^2 maps: at 32 the shared
// search is as fast or faster wherever it is kept, the lone one wherever it is taken).
constexpr double kLoneRatio = 32.0;
// A cluster whose box meets more than this many of the scene's faces per point has its points
// searched alone, before any shared search: a shared search leaves unresolved about every edge
// whose faces' planes pass through its box, which on a dense smooth surface is far more than points
// a few of its edges apart share. Counted on the clusters of a 1.6M-triangle sculpt's texels (faces
// per point, median): 14.9 at 512² (2.4 edges apart; there the shared search took 2.8x the lone
// one's time per point, K = 20, one thread), 4.0 at 1024² (1.1x), 1.3 at 2048² (0.77x); a vertex
// bake of beast Loop x1 3.7 (at most 5.4 in nine clusters of ten; the shared search 0.7x), the
// bench's bake-like texels 0.35 or none (ground).
constexpr double kLoneFacesPerPoint = 6.0;

// Cuts the curve order into clusters; returns the offsets of their first points (and the end).
std::vector<uint32_t> cluster_offsets(const Mesh& mesh, const std::vector<uint32_t>& order, const double* points,
                                      int threads) {
    // A short call still keeps every thread busy: at least two clusters per thread.
    const size_t most_points = std::max<size_t>(64, std::min(kClusterPoints, order.size() / (2 * size_t(threads))));
    std::vector<Vec3> local(order.size());
    for (size_t k = 0; k < order.size(); ++k) {
        const uint32_t i = order[k];
        local[k] = mesh.to_local({points[3 * i], points[3 * i + 1], points[3 * i + 2]});
    }
    std::vector<double> steps(local.size() > 1 ? local.size() - 1 : 0);
    for (size_t k = 1; k < local.size(); ++k) steps[k - 1] = max_abs_component(local[k] - local[k - 1]);
    double jump = kClusterReach;
    if (!steps.empty()) {
        std::vector<double> sorted = steps;
        std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
        jump = min_of(jump, kClusterJump * sorted[sorted.size() / 2]);
    }
    // A point farther than kShareStep from both its neighbours along the curve is a cluster of its own.
    std::vector<char> isolated(local.size());
    for (size_t k = 0; k < local.size(); ++k)
        isolated[k] = (k == 0 || steps[k - 1] > kShareStep) && (k + 1 == local.size() || steps[k] > kShareStep);
    std::vector<uint32_t> offsets;
    Box<3> box;
    for (size_t k = 0; k < local.size(); ++k) {
        Box<3> grown = box;
        grown.extend_point(local[k]);
        const bool fits = !offsets.empty() && !isolated[k] && !isolated[k - 1] && k - offsets.back() < most_points &&
                          steps[k - 1] <= jump && grown.extent(0) <= 2 * kClusterReach &&
                          grown.extent(1) <= 2 * kClusterReach && grown.extent(2) <= 2 * kClusterReach;
        if (fits) {
            box = grown;
            continue;
        }
        offsets.push_back(uint32_t(k));
        box = Box<3>();
        box.extend_point(local[k]);
    }
    offsets.push_back(uint32_t(order.size()));
    return offsets;
}

// A piece of a call's work for one thread at a time: the points [begin, end) of the curve order,
// one cluster that shares a search, or a packet of points searched alone.
struct WorkUnit {
    uint32_t begin, end;
    bool lone;
};

// The clusters as work units, the points of clusters too small to share a search gathered into
// packets of lone points (with `lone_search`; else every cluster as it is).
std::vector<WorkUnit> work_units(const std::vector<uint32_t>& offsets, bool lone_search, int threads) {
    std::vector<WorkUnit> units;
    const size_t total = offsets.back();
    // Packets small enough that a short call still gives every thread two of them.
    const size_t packet = std::max<size_t>(8, std::min(kLonePacket, total / (2 * size_t(threads))));
    for (size_t c = 0; c + 1 < offsets.size(); ++c) {
        const uint32_t begin = offsets[c], end = offsets[c + 1];
        if (!lone_search || end - begin >= kFewestShared) {
            units.push_back({begin, end, false});
            continue;
        }
        for (uint32_t k = begin; k < end; ++k) {
            if (units.empty() || !units.back().lone || units.back().end - units.back().begin >= packet)
                units.push_back({k, k + 1, true});
            else
                ++units.back().end;
        }
    }
    return units;
}

// Estimated work (ns) for `points` points to use a set of candidates: per point, about 2 ns per
// candidate (its end points filtered) and 0.5 ns more per unresolved one (its contour test), plus
// about 4 ns per candidate to set the filter up once (measured on the models in ../shared/models).
double candidate_work(size_t points, const ContourCandidates& candidates) {
    const double unresolved = double(candidates.unresolved.size());
    const double all = unresolved + double(candidates.resolved.size());
    return double(points) * (2.0 * all + 0.5 * unresolved) + 4.0 * all;
}

void write_stats(const PointStats& stats, int32_t* s) {
    s[0] = stats.contour_edges;
    s[1] = stats.nodes_visited;
    s[2] = stats.edges_tested;
    s[3] = stats.crossings;
    s[4] = stats.anchor_attempts;
    s[5] = stats.inconsistent;
    s[6] = stats.moved_off_face;
    s[7] = stats.cluster_points;
    s[8] = stats.edges_projected;
    s[9] = stats.sphere_faces;
}

}  // namespace

void Integrator::clear_sh(const ShOutputs& out, int64_t i) const {
    if (!sh_) return;
    const int count = sh_->count();
    if (out.geometry) std::fill_n(out.geometry + count * i, count, 0.0);
    if (out.radiance) std::fill_n(out.radiance + 3 * count * i, 3 * count, 0.0);
    if (out.lights) std::fill_n(out.lights + 3 * count * i, 3 * count, 0.0);
}

void Integrator::integrate(ThreadPool& pool, int64_t count, const double* points, const double* normals,
                           double* geometry_out, double* radiance_out, int32_t* stats_out, int32_t* contact_out,
                           double* lights_out, const ShOutputs& sh) const {
    const std::vector<uint32_t> order = coherent_order(scene_.mesh(), count, points);
    const std::vector<uint32_t> offsets = cluster_offsets(scene_.mesh(), order, points, pool.size());
    const std::vector<WorkUnit> units = work_units(offsets, lone_search_applies(), pool.size());
    std::vector<Scratch> scratch(size_t(pool.size()));
    for (Scratch& s : scratch) {
        s.lamps_out = lights_ ? lights_out : nullptr;
        if (sh_) s.sh_out = {sh.geometry, environment_ ? sh.radiance : nullptr, lights_ ? sh.lights : nullptr};
        s.exact_out = environment_ ? nullptr : sh.exact_moments;
        s.contact_out = contact_out;
    }
    pool.parallel_for(0, int64_t(units.size()), 1, [&](int64_t begin, int64_t end, int worker) {
        for (int64_t u = begin; u < end; ++u) {
            const WorkUnit& unit = units[size_t(u)];
            auto run = unit.lone ? &Integrator::integrate_lone : &Integrator::integrate_cluster;
            (this->*run)(order.data() + unit.begin, unit.end - unit.begin, points, normals, scratch[size_t(worker)],
                         geometry_out, radiance_out, stats_out);
        }
    });
}

bool Integrator::lone_search_applies() const {
    // The world's integral is what a lone search serves (lamps take every contour edge of a lone point).
    return !settings_.brute_force_contours && settings_.integrate_world;
}

size_t Integrator::place_points(const uint32_t* indices, size_t count, const double* points, const double* normals,
                                Scratch& scratch, double* geometry_out, double* radiance_out,
                                int32_t* stats_out) const {
    const bool tangent = environment_ == nullptr;
    // Each point's place off its surface (surface_point.h), unit normal and frame. A point where two
    // surfaces meet is fully occluded: written here, and no part of any search.
    scratch.cluster.clear();
    scratch.cluster_indices.clear();
    for (size_t k = 0; k < count; ++k) {
        const int64_t i = indices[k];
        const Vec3 normal = {normals[3 * i], normals[3 * i + 1], normals[3 * i + 2]};
        // Rescaled first only where the squares would under- or overflow (as the binding does).
        const double largest = max_abs_component(normal);
        ClusterPoint point;
        point.n = normalize(largest < 1e-150 || largest > 1e150 ? normal / largest : normal);
        const ShadeOrigin origin = place_shade_point(scene_.mesh(), scene_.ray_bvh(),
                                                     {points[3 * i], points[3 * i + 1], points[3 * i + 2]}, point.n,
                                                     scratch.surface);
        if (origin.contact == SurfaceContact::Touching) {
            std::fill(geometry_out + 4 * i, geometry_out + 4 * i + 4, 0.0);
            if (radiance_out && environment_) std::fill_n(radiance_out + kRadianceMoments * i, kRadianceMoments, 0.0);
            if (scratch.lamps_out) std::fill_n(scratch.lamps_out + kLightMoments * i, kLightMoments, 0.0);
            if (scratch.exact_out) std::fill_n(scratch.exact_out + 4 * i, 4, 0.0);
            clear_sh(scratch.sh_out, i);
            if (scratch.contact_out) scratch.contact_out[i] = int32_t(origin.contact);
            if (stats_out) {
                PointStats stats;
                stats.moved_off_face = int32_t(origin.contact);
                write_stats(stats, stats_out + kPointStatsFields * i);
            }
            continue;
        }
        point.p = origin.position;
        point.contact = origin.contact;
        point.frame = tangent ? tangent_frame(point.n) : world_frame_;
        point.bounded = bounded_at(point.p);
        scratch.cluster.push_back(point);
        scratch.cluster_indices.push_back(uint32_t(i));
    }
    return scratch.cluster.size();
}

void Integrator::integrate_cluster(const uint32_t* indices, size_t count, const double* points, const double* normals,
                                   Scratch& scratch, double* geometry_out, double* radiance_out,
                                   int32_t* stats_out) const {
    const size_t kept = place_points(indices, count, points, normals, scratch, geometry_out, radiance_out, stats_out);
    if (kept == 0) return;
    const uint32_t* kept_indices = scratch.cluster_indices.data();
    // No search without the world's integral where no lamp needs contour edges (shadow rays only).
    if (settings_.brute_force_contours || (!settings_.integrate_world && !(lights_ && lights_->casts_soft_shadows()))) {
        integrate_points(kept_indices, 0, kept, nullptr, scratch, geometry_out, radiance_out, stats_out);
        return;
    }
    // Too far apart to share much: every point searched alone, a packet at a time.
    auto search_alone = [&] {
        const std::vector<uint32_t> kept_points = scratch.cluster_indices;
        for (size_t begin = 0; begin < kept_points.size(); begin += kLonePacket)
            integrate_lone(kept_points.data() + begin, std::min(kLonePacket, kept_points.size() - begin), points, normals,
                           scratch, geometry_out, radiance_out, stats_out);
    };
    const PointBox query = point_box(0, kept, scratch);
    if (lone_search_applies() && too_sparse_to_share(query, kept, scratch)) {
        search_alone();
        return;
    }
    // One contour search for the whole cluster, refined for smaller parts of it where that pays.
    ContourSearchStats search;
    scene_.dual_bvh().find_candidates(query, scratch.root, search);
    if (lone_search_applies() &&
        double(scratch.root.unresolved.size()) > kLoneRatio * double(scratch.root.resolved.size() + 1)) {
        search_alone();
        return;
    }
    integrate_part(kept_indices, 0, kept, 0, scratch.root, search, scratch, geometry_out, radiance_out, stats_out);
}

void Integrator::integrate_lone(const uint32_t* indices, size_t count, const double* points, const double* normals,
                                Scratch& scratch, double* geometry_out, double* radiance_out, int32_t* stats_out) const {
    const size_t kept = place_points(indices, count, points, normals, scratch, geometry_out, radiance_out, stats_out);
    if (kept == 0) return;
    scratch.lone_points.resize(kept);
    for (size_t k = 0; k < kept; ++k) {
        ClusterPoint& point = scratch.cluster[k];
        point.lone = int(k);
        scratch.lone_points[k] = {point.p, point.n, point.frame, point.bounded ? settings_.max_distance : INFINITY};
    }
    scene_.dual_bvh().find_lone_contours(scratch.lone_points.data(), kept, environment_ == nullptr, isolines_,
                                         special_runs_, scratch.lone, scratch.lone_contours.data(), scratch.lone_stats.data());
    integrate_points(scratch.cluster_indices.data(), 0, kept, nullptr, scratch, geometry_out, radiance_out, stats_out);
}

bool Integrator::too_sparse_to_share(const PointBox& query, size_t count, Scratch& scratch) const {
    scratch.box_faces.clear();
    scene_.ray_bvh().faces_in_box(query.centre - query.half_extent, query.centre + query.half_extent,
                                  scratch.box_faces);
    return double(scratch.box_faces.size()) > kLoneFacesPerPoint * double(count);
}

PointBox Integrator::point_box(size_t begin, size_t end, const Scratch& scratch) const {
    Box<3> box;
    for (size_t k = begin; k < end; ++k) box.extend_point(scratch.cluster[k].p);
    PointBox query;
    query.centre = {box.center(0), box.center(1), box.center(2)};
    query.half_extent = {0.5 * box.extent(0), 0.5 * box.extent(1), 0.5 * box.extent(2)};
    // The tangent frame clips every edge to the hemisphere, so whole nodes below every point's
    // tangent plane can go; the world frame tracks W around whole loops and needs them all.
    query.cull_below = environment_ == nullptr;
    if (query.cull_below) {
        Vec3 sum;
        for (size_t k = begin; k < end; ++k) sum += scratch.cluster[k].n;
        query.mean_normal = length(sum) > 0 ? normalize(sum) : scratch.cluster[begin].n;
        for (size_t k = begin; k < end; ++k)
            query.normal_spread = max_of(query.normal_spread, length(scratch.cluster[k].n - query.mean_normal));
        // Normals that spread over more than a hemisphere make the test empty: do without it.
        if (!(query.normal_spread < 1.0)) query.cull_below = false;
    }
    // Within max_distance: what lies outside every point's ball cannot occlude any of them.
    bool all_bounded = true;
    for (size_t k = begin; k < end && all_bounded; ++k) all_bounded = scratch.cluster[k].bounded;
    if (all_bounded) query.max_distance = settings_.max_distance;
    return query;
}

void Integrator::integrate_part(const uint32_t* indices, size_t begin, size_t end, int level,
                                ContourCandidates& candidates, const ContourSearchStats& search,
                                Scratch& scratch, double* geometry_out, double* radiance_out,
                                int32_t* stats_out) const {
    // Halve the box while the halves' own (refined) candidates cost less than these: a smaller box
    // leaves fewer edges unresolved, but each half sets its filter up again.
    const size_t count = end - begin;
    if (level < kMaxHalvings && count >= kSmallestHalved && candidates.unresolved.size() * 16 > candidates.resolved.size()) {
        const size_t middle = begin + count / 2;  // the curve order keeps each half compact
        ContourCandidates* halves = scratch.levels[size_t(level)].data();
        // Leaving out resolved edges below a half's horizons pays only where its normals spread
        // much less than the whole's.
        const PointBox whole = point_box(begin, end, scratch);
        const PointBox first = point_box(begin, middle, scratch), second = point_box(middle, end, scratch);
        auto tighter = [&](const PointBox& half) {
            return half.cull_below && half.normal_spread < 0.7 * (whole.cull_below ? whole.normal_spread : 2.0);
        };
        ensure_arrays(candidates);
        scene_.dual_bvh().refine_candidates(candidates, first, tighter(first), halves[0]);
        scene_.dual_bvh().refine_candidates(candidates, second, tighter(second), halves[1]);
        if (candidate_work(middle - begin, halves[0]) + candidate_work(end - middle, halves[1]) <
            candidate_work(count, candidates)) {
            integrate_part(indices, begin, middle, level + 1, halves[0], search, scratch, geometry_out, radiance_out,
                           stats_out);
            integrate_part(indices, middle, end, level + 1, halves[1], search, scratch, geometry_out, radiance_out,
                           stats_out);
            return;
        }
    }
    scratch.filter.assign(candidates);
    leave_out_quiet_candidates(begin, end, scratch.filter.centre(), scratch);
    integrate_points(indices, begin, end, &search, scratch, geometry_out, radiance_out, stats_out);
}

void Integrator::leave_out_quiet_candidates(size_t begin, size_t end, Vec3 centre, Scratch& scratch) const {
    // Points that share a frame (the world frame, or a flat patch's tangent frame) see most far
    // candidates inside one strip from all of them: testing those once for the whole box costs
    // about what testing them at a few points does.
    if (end - begin < kSmallestSharedFilter) return;
    const Frame& frame = scratch.cluster[begin].frame;
    Vec3 lo = frame.to_local(scratch.cluster[begin].p - centre), hi = lo;
    double norm = 0.0;
    for (size_t k = begin; k < end; ++k) {
        const ClusterPoint& point = scratch.cluster[k];
        const Frame& f = point.frame;
        if (!(f.row0.x == frame.row0.x && f.row0.y == frame.row0.y && f.row0.z == frame.row0.z &&
              f.row1.x == frame.row1.x && f.row1.y == frame.row1.y && f.row1.z == frame.row1.z &&
              f.row2.x == frame.row2.x && f.row2.y == frame.row2.y && f.row2.z == frame.row2.z))
            return;
        const Vec3 d = point.p - centre;
        const Vec3 offset = frame.to_local(d);
        lo = {min_of(lo.x, offset.x), min_of(lo.y, offset.y), min_of(lo.z, offset.z)};
        hi = {max_of(hi.x, offset.x), max_of(hi.y, offset.y), max_of(hi.z, offset.z)};
        norm = max_of(norm, std::fabs(d.x) + std::fabs(d.y) + std::fabs(d.z));
    }
    scratch.filter.leave_out_quiet(frame, environment_ == nullptr, isolines_, lo, hi, norm);
}

void Integrator::integrate_points(const uint32_t* indices, size_t begin, size_t end, const ContourSearchStats* search,
                                  Scratch& scratch, double* geometry_out, double* radiance_out,
                                  int32_t* stats_out) const {
    if (search && scratch.lamps_out && lights_->casts_soft_shadows()) {
        // The candidates that may lie between these points and a lamp, once for all of them.
        Box<3> box;
        for (size_t k = begin; k < end; ++k) box.extend_point(scratch.cluster[k].p);
        const Vec3 centre = {box.center(0), box.center(1), box.center(2)};
        double radius = 0.0;
        for (size_t k = begin; k < end; ++k) radius = max_of(radius, length(scratch.cluster[k].p - centre));
        scratch.lamp_edges.assign(scratch.filter.candidates(), lights_->shafts(), centre, radius);
    }
    scratch.count_contours = stats_out != nullptr;
    for (size_t k = begin; k < end; ++k) {
        const ClusterPoint& point = scratch.cluster[k];
        const int64_t i = indices[k];
        PointStats stats;
        stats.moved_off_face = int32_t(point.contact);
        stats.cluster_points = point.lone >= 0 ? 1 : int32_t(end - begin);
        stats.nodes_visited = point.lone >= 0 ? scratch.lone_stats[size_t(point.lone)].nodes_visited
                                               : (search ? int32_t(search->nodes_visited) : 0);
        // Lamps: their regions at this point, then (after the world's integral, if any) their own lines.
        double* lamps = scratch.lamps_out ? scratch.lamps_out + kLightMoments * i : nullptr;
        if (lamps) lights_->prepare(point.p, point.n, scratch.lights);
        if (settings_.integrate_world) {
            integrate_point(point, scratch, geometry_out + 4 * i,
                            radiance_out && environment_ ? radiance_out + kRadianceMoments * i : nullptr, stats);
            if (scratch.exact_out) {
                const Moments& m = scratch.exact_moments;
                const Vec3 first_moment = point.frame.to_world({m.x, m.y, m.z});
                double* out = scratch.exact_out + 4 * i;
                out[0] = m.solid_angle;
                out[1] = first_moment.x;
                out[2] = first_moment.y;
                out[3] = first_moment.z;
            }
            if (sh_) {
                const int count = sh_->count();
                scratch.sh.finish(point.frame, scratch.sh_out.geometry ? scratch.sh_out.geometry + count * i : nullptr,
                                  scratch.sh_out.radiance ? scratch.sh_out.radiance + 3 * count * i : nullptr);
            }
        } else {
            std::fill_n(geometry_out + 4 * i, 4, 0.0);
            if (scratch.exact_out) std::fill_n(scratch.exact_out + 4 * i, 4, 0.0);
            clear_sh({scratch.sh_out.geometry, scratch.sh_out.radiance, nullptr}, i);
        }
        if (lamps) integrate_lamps(point, scratch, lamps);
        if (scratch.contact_out) scratch.contact_out[i] = int32_t(point.contact);
        if (stats_out) write_stats(stats, stats_out + kPointStatsFields * i);
    }
}

void Integrator::bucket_piece(const OctantPiece& piece, int depth_change, Scratch& scratch) const {
    // Kept only for an anchor off the line v = 0, which needs every piece (see find_anchor).
    if (piece.diamond > 0 && scratch.keep_upper_pieces) scratch.upper_pieces.push_back({piece, depth_change});
    const double du = piece.u1 - piece.u0;
    if (du != 0.0) {
        // Isolines with umin <= u_i < umax: a half-open rule, so a vertex that lands exactly on an
        // isoline is counted once along a chain of pieces.
        const double umin = min_of(piece.u0, piece.u1), umax = max_of(piece.u0, piece.u1);
        const int i_begin = isolines_.lower_bound(umin), i_end = isolines_.lower_bound(umax);
        if (i_begin < i_end) {
            const int change = du > 0 ? depth_change : -depth_change;
            const double vmin = min_of(piece.v0, piece.v1), vmax = max_of(piece.v0, piece.v1);
            const double slope = (piece.v1 - piece.v0) / du;
            for (int i = i_begin; i < i_end; ++i) {
                // At an end point the end's own v, exactly: the start-depth table counts a piece
                // that leaves v = 0 from (u_i, 0) below the isoline's start, and so must the bucket.
                const double u = isolines_.u[i];
                const double v = u == piece.u0   ? piece.v0
                                 : u == piece.u1 ? piece.v1
                                                 : min_of(vmax, max_of(vmin, piece.v0 + (u - piece.u0) * slope));
                const double w = isolines_.lines[i].w;
                // Loop parameter: +z diamond v in (0, w] -> s = v; -z diamond -> s = 2w - v;
                // +z diamond v in [-w, 0] -> s = 4w + v. Crossings at v = 0 count as below the
                // isoline's start, which sits just above v = 0.
                const double s = piece.diamond > 0 ? (v > 0.0 ? v : 4.0 * w + v) : 2.0 * w - v;
                scratch.entries.push_back({s, int32_t(i), int32_t(change)});
            }
        }
    }
    if (piece.diamond > 0) {
        const AnchorLineCrossing line = anchor_line_crossing(piece.u0, piece.v0, piece.u1, piece.v1);
        if (line.crosses) {
            // The piece leaves the line v = 0 (into v > 0): a crossing of the anchor's path.
            scratch.crossings.push_back({line.u, int32_t(line.side), int32_t(line.rising ? -depth_change : depth_change)});
        }
    }
}

void Integrator::bucket_sphere_boundary(Vec3 p, const Frame& frame, Scratch& scratch, PointStats& stats) const {
    find_sphere_boundary(scene_.mesh(), scene_.ray_bvh(), p, frame, settings_.max_distance, scratch.sphere_faces,
                         scratch.sphere);
    stats.sphere_faces = scratch.sphere.faces;
    for (const auto& [piece, change] : scratch.sphere.chords) bucket_piece(piece, change, scratch);
    for (const SphereArcPiece& arc : scratch.sphere.arcs)
        bucket_sphere_arc(
            arc, isolines_,
            [&](int line, double v, int change) {
                // Upper diamond only: s = v above v = 0, 4w + v from v = 0 down (as bucket_piece).
                const double w = isolines_.lines[line].w;
                scratch.entries.push_back({v > 0.0 ? v : 4.0 * w + v, int32_t(line), int32_t(change)});
            },
            [&](double u, int side, int change) { scratch.crossings.push_back({u, int32_t(side), int32_t(change)}); });
}

Integrator::AnchorResult Integrator::find_anchor(Vec3 p, const Frame& frame, Scratch& scratch, PointStats& stats,
                                                 bool off_line, double ray_limit, double& anchor_u,
                                                 int& anchor_depth) const {
    const std::vector<LineCrossing>& crossings = scratch.crossings;
    auto clear_of_crossings = [&](double u) {
        auto next = std::lower_bound(crossings.begin(), crossings.end(), u,
                                     [](const LineCrossing& c, double x) { return c.u < x; });
        return (next == crossings.end() || next->u - u > kAnchorClearance) &&
               (next == crossings.begin() || u - (next - 1)->u > kAnchorClearance);
    };
    // Candidates for u_a: the fixed generic values, then the middles of the widest gaps between
    // crossings of v = 0 (so some u_a is always clear, however dense the crossings).
    scratch.gap_candidates.assign(std::begin(kAnchorCandidates), std::end(kAnchorCandidates));
    {
        std::vector<std::pair<double, double>> gaps;  // (width, middle)
        double previous = -0.95;
        for (const LineCrossing& c : crossings) {
            const double u = min_of(0.95, max_of(-0.95, c.u));
            if (u > previous) gaps.push_back({u - previous, 0.5 * (u + previous)});
            previous = max_of(previous, u);
        }
        if (0.95 > previous) gaps.push_back({0.95 - previous, 0.5 * (0.95 + previous)});
        std::sort(gaps.begin(), gaps.end(), [](const auto& a, const auto& b) { return a.first > b.first; });
        for (size_t g = 0; g < gaps.size() && g < 4; ++g) scratch.gap_candidates.push_back(gaps[g].second);
    }
    // Heights for the anchoring ray above or below v = 0 (as fractions of the isoline's half
    // length), used when the ray along v = 0 itself grazes an edge: the path then runs from
    // (u_a, v_a) straight to (u_a, 0+), and the contour pieces it crosses are counted on the way.
    constexpr double kHeights[] = {0.0, 0.0317, -0.0421, 0.0577, -0.0719, 0.1123, -0.1391};
    // Every candidate on the line v = 0 first; off it only if they all fail.
    bool have_fallback = false;
    for (int stage = 0; stage < 2; ++stage) {
        if (stage == 1 && !off_line) return AnchorResult::NeedsEveryPiece;
        for (double u : scratch.gap_candidates) {
            if (!clear_of_crossings(u)) continue;
            const double w = 1.0 - std::fabs(u);
            for (double height : kHeights) {
                if ((height == 0.0) != (stage == 0)) continue;
                const double v = height * w;
                int on_the_way = 0;  // change of W from (u, v) to (u, 0+)
                bool clear = true;
                // A piece from u0 to u1 that meets the path at `crossing`; false when too close to call.
                auto walk_past = [&](double u0, double u1, double crossing, int change) {
                    if (std::fabs(crossing - v) <= kAnchorClearance || std::fabs(crossing) <= kAnchorClearance)
                        return false;
                    const int up = u1 > u0 ? change : -change;  // moving towards +v
                    if (v > 0.0 && crossing > 0.0 && crossing < v) on_the_way -= up;  // walking down
                    if (v < 0.0 && crossing < 0.0 && crossing > v) on_the_way += up;  // walking up
                    return true;
                };
                if (v != 0.0) {
                    for (const auto& [piece, change] : scratch.upper_pieces) {
                        const double umin = min_of(piece.u0, piece.u1), umax = max_of(piece.u0, piece.u1);
                        if (!(umin <= u && u < umax)) continue;
                        const double crossing = piece.v0 + (u - piece.u0) * (piece.v1 - piece.v0) / (piece.u1 - piece.u0);
                        if (!(clear = walk_past(piece.u0, piece.u1, crossing, change))) break;
                    }
                    const size_t arcs = ray_limit < INFINITY ? scratch.sphere.arcs.size() : 0;
                    for (size_t a = 0; clear && a < arcs; ++a) {
                        const SphereArcPiece& arc = scratch.sphere.arcs[a];
                        if (!(min_of(arc.u0, arc.u1) <= u && u < max_of(arc.u0, arc.u1))) continue;
                        clear = walk_past(arc.u0, arc.u1, sphere_arc_v_at(arc, u), arc.depth_change);
                    }
                }
                if (!clear) continue;
                ++stats.anchor_attempts;
                const Vec3 direction = frame.to_world({u, v, 1.0 - std::fabs(u) - std::fabs(v)});
                const RayCount count = scene_.ray_bvh().count_crossings(p, direction, ray_limit / length(direction));
                if (!count.ambiguous) {
                    anchor_u = u;
                    anchor_depth = count.crossings + on_the_way;
                    return AnchorResult::Anchored;
                }
                if (!have_fallback) {
                    anchor_u = u;
                    anchor_depth = count.crossings + on_the_way;
                    have_fallback = true;
                }
                if (stats.anchor_attempts >= 64) return AnchorResult::Failed;
            }
        }
    }
    return AnchorResult::Failed;
}

void Integrator::gather_contours(const ClusterPoint& point, bool every_piece, Scratch& scratch, PointStats& stats) const {
    scratch.contours.clear();
    const bool tangent = environment_ == nullptr;
    if (settings_.brute_force_contours) {
        // The tangent frame clips every edge to the hemisphere below, so whole-node culling suffices.
        ContourSearchStats search;
        scene_.dual_bvh().find_contours_brute_force(point.p, point.n, tangent ? HalfSpaceFilter::Nodes : HalfSpaceFilter::None,
                                                    scratch.contours, search);
        stats.contour_edges = int32_t(scratch.contours.size());
        stats.edges_tested = int32_t(search.edges_tested);
        stats.edges_projected = stats.contour_edges;
        return;
    }
    if (point.lone >= 0) {
        // Searched alone: the edges its search kept, or every contour edge where every piece is
        // needed (or where every contour edge is to be counted).
        const std::vector<ContourEdge>& kept = scratch.lone_contours[size_t(point.lone)];
        stats.edges_tested = scratch.lone_stats[size_t(point.lone)].edges_tested;
        stats.contour_edges = int32_t(kept.size());
        if (every_piece || scratch.count_contours) {
            ContourSearchStats search;
            scene_.dual_bvh().find_contours(point.p, point.n, tangent ? HalfSpaceFilter::Nodes : HalfSpaceFilter::None,
                                            scratch.contours, search, nullptr,
                                            point.bounded ? settings_.max_distance : INFINITY);
            stats.contour_edges = int32_t(scratch.contours.size());
        }
        if (!every_piece) scratch.contours = kept;
        stats.edges_projected = int32_t(scratch.contours.size());
        return;
    }
    // The cluster's candidates at this point: its contour edges, those that can add anything to
    // the sweep only unless every piece is needed (an anchor off the line v = 0).
    const ContourCandidates& candidates = scratch.filter.candidates();
    size_t contours = scratch.filter.select(point.p, point.frame, tangent, isolines_, every_piece,
                                            scratch.count_contours, scratch.contours);
    // Non-manifold edges with three or more faces, one by one.
    for (uint32_t index : candidates.unresolved_special) {
        const int change = scene_.dual_bvh().special_change(index, point.p);
        if (change == 0) continue;
        const Mesh& mesh = scene_.mesh();
        const uint32_t edge = mesh.special_edges[index];
        scratch.contours.push_back({edge, change, mesh.positions[mesh.edges[edge][0]], mesh.positions[mesh.edges[edge][1]]});
        ++contours;
    }
    stats.edges_tested = int32_t(candidates.unresolved.size() + candidates.unresolved_special.size());
    stats.contour_edges = int32_t(contours);
    stats.edges_projected = int32_t(scratch.contours.size());
}

void Integrator::integrate_lamps(const ClusterPoint& point, Scratch& scratch, double lamps[]) const {
    // The lamps' own selection of the point's contour edges: those that may reach into a lamp's
    // region (the world's selection keeps only edges that cross its isolines).
    std::fill_n(lamps, kLightMoments, 0.0);
    scratch.lamp_contours.clear();
    if (lights_->needs_contours(scratch.lights)) {
        if (settings_.brute_force_contours) {
            ContourSearchStats search;
            scene_.dual_bvh().find_contours_brute_force(point.p, point.n, HalfSpaceFilter::Nodes, scratch.lamp_contours,
                                                        search);
        } else if (point.lone >= 0) {
            // Searched alone: every contour edge, a superset of those that reach the lamps.
            ContourSearchStats search;
            scene_.dual_bvh().find_contours(point.p, point.n, HalfSpaceFilter::Nodes, scratch.lamp_contours, search);
        } else {
            scratch.lamp_edges.select(point.p, scratch.lights.keep_cones, scratch.lamp_contours);
            const Mesh& mesh = scene_.mesh();
            for (uint32_t index : scratch.filter.candidates().unresolved_special) {
                const int change = scene_.dual_bvh().special_change(index, point.p);
                if (change == 0) continue;
                const uint32_t edge = mesh.special_edges[index];
                scratch.lamp_contours.push_back(
                    {edge, change, mesh.positions[mesh.edges[edge][0]], mesh.positions[mesh.edges[edge][1]]});
            }
        }
    }
    LightStats light_stats;
    double* sh_lamps = nullptr;
    if (scratch.sh_out.lights) {
        // The point's place in the call: that of its lamp moments.
        const int count = 3 * sh_->count();
        sh_lamps = scratch.sh_out.lights + count * (lamps - scratch.lamps_out) / kLightMoments;
        std::fill_n(sh_lamps, count, 0.0);
    }
    lights_->integrate(point.p, point.n, scratch.lamp_contours, scratch.lights, lamps, light_stats, sh_lamps);
}

void Integrator::integrate_exact_strips(Scratch& scratch) const {
    // W at (u, 0+): that at the isoline u_i of u's strip, plus the crossings of v = 0 between.
    const std::vector<LineCrossing>& crossings = scratch.crossings;  // sorted by u
    int strip = 0;
    size_t near_begin = 0, near_end = 0;  // the crossings with u in the strip's [a, b]
    auto depth_at = [&](double u) {
        const double centre = isolines_.u[size_t(strip)];
        int depth = scratch.start_depth[size_t(strip)];
        for (size_t k = near_begin; k < near_end; ++k) {
            const LineCrossing& c = crossings[k];
            if (crossing_before(c, u) && !crossing_before(c, centre)) depth += c.change;
            if (crossing_before(c, centre) && !crossing_before(c, u)) depth -= c.change;
        }
        return depth;
    };
    const std::function<int(double)> depth_function = depth_at;
    Moments& moments = scratch.exact_moments;
    const bool sh = sh_ && scratch.sh_out.geometry;
    for (; strip < isolines_.K; ++strip) {
        if (!scratch.exact.cut(strip)) {
            // Visibility is constant across the strip: open (its exact integral) or closed.
            if (scratch.start_depth[size_t(strip)] != 0) continue;
            const Moments& open = isolines_.upper_strip[size_t(strip)];
            moments.solid_angle += open.solid_angle;
            moments.x += open.x;
            moments.y += open.y;
            moments.z += open.z;
            if (sh) scratch.sh.add_open_strip(strip);
            continue;
        }
        const double a = -1.0 + strip * isolines_.du, b = -1.0 + (strip + 1) * isolines_.du;
        while (near_begin < crossings.size() && crossings[near_begin].u < a) ++near_begin;
        near_end = max_of(near_end, near_begin);
        while (near_end < crossings.size() && crossings[near_end].u <= b) ++near_end;
        scratch.exact.integrate_strip(strip, depth_function, scratch.node_segments);
        int node = -1;
        Isoline line{};
        for (const NodeSegment& segment : scratch.node_segments) {
            if (segment.node != node) {
                node = segment.node;
                line = isoline_at(segment.u);
                if (sh) scratch.sh.begin_node(segment.u);
            }
            const double wt = segment.weight;
            add_octant_moments(line, line_primitives(line, segment.t0), line_primitives(line, segment.t1), segment.sy,
                               +1, {wt, wt, wt, wt}, moments);
            if (sh) scratch.sh.add_node_segment(segment.sy, segment.t0, segment.t1, wt);
        }
    }
}

void Integrator::integrate_point(const ClusterPoint& point, Scratch& scratch, double geometry[4], double* radiance,
                                 PointStats& stats) const {
    const Vec3 p = point.p, n = point.n;
    const Frame& frame = point.frame;
    const bool tangent = environment_ == nullptr;
    const Vec3 n_frame = frame.to_local(n);
    const int K = isolines_.K;
    const double max_distance = settings_.max_distance;
    const bool bounded = point.bounded;
    const double ball2 = max_distance * max_distance;
    // The exact strip rule needs every contour piece of the +z diamond, also those that cross no
    // isoline (they still cut their strip), and the depth at any u on the line v = 0.
    const bool exact = scratch.exact_out != nullptr && tangent && !bounded;

    // 1-3, twice at most: the first pass leaves out contour edges that cross no isoline and not
    // the line v = 0, which is exact for the sweep; only an anchor off that line (rare) needs
    // every piece, and then the pass is repeated with all of them.
    double anchor_u = 0.0;
    int anchor_depth = 0;
    for (int pass = 0; pass < 2; ++pass) {
        const bool prune = pass == 0 && !settings_.brute_force_contours && !exact;
        // 1. Contour edges.
        gather_contours(point, !prune, scratch, stats);

        // 2. Project them, octant by octant, and bucket their crossings with the isolines.
        scratch.entries.clear();
        scratch.crossings.clear();
        scratch.upper_pieces.clear();
        scratch.keep_upper_pieces = !prune;
        for (const ContourEdge& contour : scratch.contours) {
            Vec3 a = frame.to_local(contour.a - p);
            Vec3 b = frame.to_local(contour.b - p);
            // Only the part within reach bounds anything (first, on the canonical end points: the
            // sphere arcs meet it there bit for bit).
            if (bounded && !clip_segment_to_ball(a, b, ball2)) continue;
            // Clip to the visible hemisphere; the arc keeps its orientation from a to b.
            if (tangent && !clip_to_upper_hemisphere(a, b)) continue;
            if (!crosses_octant_plane(a, b, !tangent)) {
                // The common case, a short edge inside one octant: one piece, no splitting. (An edge
                // inside one octant cannot pass through the point, only end at it.)
                const double norm_a = std::fabs(a.x) + std::fabs(a.y) + std::fabs(a.z);
                const double norm_b = std::fabs(b.x) + std::fabs(b.y) + std::fabs(b.z);
                if (!(norm_a > 0.0 && norm_b > 0.0)) continue;
                const OctantPiece piece = {a.x / norm_a, a.y / norm_a, b.x / norm_b, b.y / norm_b, a.z + b.z >= 0.0 ? 1 : -1};
                bucket_piece(piece, contour.depth_change, scratch);
                continue;
            }
            // An edge whose line passes through the point has no arc.
            const Vec3 m = cross(a, b);
            if (!(dot(m, m) > 1e-28 * dot(a, a) * dot(b, b))) continue;
            OctantPiece pieces[4];
            const int piece_count = split_into_octant_pieces(a, b, !tangent, pieces);
            for (int k = 0; k < piece_count; ++k) bucket_piece(pieces[k], contour.depth_change, scratch);
        }
        if (bounded) bucket_sphere_boundary(p, frame, scratch, stats);
        stats.crossings = int32_t(scratch.entries.size());

        // 3. Anchor: W at (u_a, 0+) on the line v = 0, from one watertight ray.
        std::sort(scratch.crossings.begin(), scratch.crossings.end(),
                  [](const LineCrossing& x, const LineCrossing& y) { return x.u != y.u ? x.u < y.u : x.side < y.side; });
        const AnchorResult anchor = find_anchor(p, frame, scratch, stats, /*off_line=*/!prune,
                                                bounded ? max_distance : INFINITY, anchor_u, anchor_depth);
        if (anchor == AnchorResult::NeedsEveryPiece) continue;
        if (anchor == AnchorResult::Failed) stats.inconsistent = 1;
        break;
    }

    // W at the start of each isoline (u_i, 0+): the anchor plus the crossings of v = 0 between.
    scratch.start_depth.resize(size_t(K));
    {
        int before_anchor = 0;
        for (const LineCrossing& c : scratch.crossings)
            if (crossing_before(c, anchor_u)) before_anchor += c.change;
        size_t j = 0;
        int accumulated = 0;
        for (int i = 0; i < K; ++i) {
            while (j < scratch.crossings.size() && crossing_before(scratch.crossings[j], isolines_.u[i]))
                accumulated += scratch.crossings[j++].change;
            scratch.start_depth[i] = anchor_depth + accumulated - before_anchor;
        }
    }

    // 4. Bucket the entries by isoline (counting sort), then sort each bucket along the loop.
    scratch.line_begin.assign(size_t(K) + 1, 0);
    for (const Entry& e : scratch.entries) ++scratch.line_begin[e.line + 1];
    for (int i = 0; i < K; ++i) scratch.line_begin[i + 1] += scratch.line_begin[i];
    scratch.sorted.resize(scratch.entries.size());
    scratch.fill.assign(scratch.line_begin.begin(), scratch.line_begin.end() - 1);
    for (const Entry& e : scratch.entries) scratch.sorted[size_t(scratch.fill[e.line]++)] = e;

    // 5. Sweep every isoline and integrate where W == 0 (and, in the world frame, above the horizon).
    const double du = isolines_.du;
    if (sh_) scratch.sh.begin_point(*sh_, sh_environment_.get(), tangent, scratch.sh_out.geometry != nullptr);
    const bool sh_strip_rule = sh_ && !exact;  // SH bands by isolines.h's strip rule (else by the nodes)
    if (exact) {
        scratch.exact.begin_point(isolines_, scratch.upper_pieces);
        scratch.exact_moments = Moments();
    }
    const StripWeights plain_weights = {du, du, du, du};  // the world frame's loops: the midpoint rule
    Moments moments;
    double radiance_frame[kRadianceMoments] = {};
    auto integrate_octant = [&](int line, int sy, int sz, double t0, double t1) {
        const Isoline& iso = isolines_.lines[line];
        if (!tangent) {
            // Hemisphere clip: n . (u, sy t, sz (w - t)) > 0 is linear in t inside the octant.
            const double alpha = n_frame.x * iso.u + n_frame.z * sz * iso.w;
            const double beta = n_frame.y * sy - n_frame.z * sz;
            if (beta == 0.0) {
                if (!(alpha > 0.0)) return;
            } else if (beta > 0.0) {
                t0 = max_of(t0, -alpha / beta);
            } else {
                t1 = min_of(t1, -alpha / beta);
            }
        }
        t0 = max_of(t0, 0.0);
        t1 = min_of(t1, iso.w);
        if (!(t1 > t0)) return;
        const LinePrimitives at0 = t0 == 0.0 ? prim_at_zero_[line] : line_primitives(iso, t0);
        const LinePrimitives at1 = t1 == iso.w ? prim_at_end_[line] : line_primitives(iso, t1);
        add_octant_moments(iso, at0, at1, sy, sz, tangent ? isolines_.upper_weights[line] : plain_weights, moments);
        if (environment_)
            environment_->add_octant_radiance(line, octant_index(sy, sz), t0, at0, t1, at1, du, radiance_frame);
        if (sh_strip_rule)
            scratch.sh.add_segment(line, sy, sz, t0, t1, tangent ? isolines_.upper_weights[line].solid_angle : du,
                                   at1.P - at0.P);
    };
    // A visible stretch [s0, s1] of the world-frame loop, split into its octants.
    auto integrate_loop = [&](int line, double s0, double s1) {
        const double w = isolines_.lines[line].w;
        if (s0 < w) integrate_octant(line, +1, +1, s0, min_of(s1, w));
        if (s1 > w && s0 < 2 * w) integrate_octant(line, +1, -1, 2 * w - min_of(s1, 2 * w), 2 * w - max_of(s0, w));
        if (s1 > 2 * w && s0 < 3 * w) integrate_octant(line, -1, -1, max_of(s0, 2 * w) - 2 * w, min_of(s1, 3 * w) - 2 * w);
        if (s1 > 3 * w) integrate_octant(line, -1, +1, 4 * w - s1, 4 * w - max_of(s0, 3 * w));
    };

    if (exact) integrate_exact_strips(scratch);
    for (int i = 0; i < K; ++i) {
        Entry* first = scratch.sorted.data() + scratch.line_begin[i];
        Entry* last = scratch.sorted.data() + scratch.line_begin[i + 1];
        const int start = scratch.start_depth[i];
        const double w = isolines_.lines[i].w;
        if (first == last) {
            if (start != 0) continue;
            if (tangent) {
                // A whole unoccluded strip: its exact integral, so open sky is exact, not O(1/K^2).
                const Moments& strip = isolines_.upper_strip[i];
                moments.solid_angle += strip.solid_angle;
                moments.x += strip.x;
                moments.y += strip.y;
                moments.z += strip.z;
                if (sh_strip_rule) scratch.sh.add_open_strip(i);
            } else {
                integrate_loop(i, 0.0, 4.0 * w);
            }
            continue;
        }
        sort_along_loop(first, last, 4.0 * w, scratch.spare_entries, scratch.bucket_counts);
        if (tangent) {
            // Up from v = 0+ to the horizon at v = w, then down from v = 0 to v = -w.
            Entry* split = first;
            int depth = start;
            double t = 0.0;
            for (; split != last && split->s <= 2.0 * w; ++split) {
                if (depth == 0) integrate_octant(i, +1, +1, t, split->s);
                t = split->s;
                depth += split->change;
            }
            if (depth == 0) integrate_octant(i, +1, +1, t, w);
            depth = start;
            t = 0.0;
            for (Entry* e = last; e != split;) {
                --e;
                const double te = 4.0 * w - e->s;
                if (depth == 0) integrate_octant(i, -1, +1, t, te);
                t = te;
                depth -= e->change;
            }
            if (depth == 0) integrate_octant(i, -1, +1, t, w);
        } else {
            int depth = start;
            double s = 0.0;
            for (Entry* e = first; e != last; ++e) {
                if (depth == 0) integrate_loop(i, s, e->s);
                s = e->s;
                depth += e->change;
            }
            if (depth == 0) integrate_loop(i, s, 4.0 * w);
            if (depth != start) stats.inconsistent = 1;  // W must come back to itself around a loop
        }
    }

    const Vec3 first_moment = frame.to_world({moments.x, moments.y, moments.z});
    geometry[0] = moments.solid_angle;
    geometry[1] = first_moment.x;
    geometry[2] = first_moment.y;
    geometry[3] = first_moment.z;
    if (radiance) {
        for (int c = 0; c < 3; ++c) {
            const Vec3 e = frame.to_world({radiance_frame[4 * c + 1], radiance_frame[4 * c + 2], radiance_frame[4 * c + 3]});
            radiance[4 * c] = radiance_frame[4 * c];
            radiance[4 * c + 1] = e.x;
            radiance[4 * c + 2] = e.y;
            radiance[4 * c + 3] = e.z;
        }
    }
}

}  // namespace sb
