#pragma once
/// \file dual_bvh.h
/// The 4D dual-space BVH of Section 3.1: every manifold edge is the segment between its two
/// (edge-oriented) face planes, and the edge is a contour edge for p exactly when the segment
/// crosses the hyperplane {f : f . (p, 1) = 0}. Each node keeps its dual bounds in a frame centred
/// on the node (which keeps them thin), and a primal bounding sphere, so whole nodes below the
/// tangent plane of p are skipped (the visible half-space filter).

#include <array>
#include <cmath>
#include <cstdint>
#include <vector>

#include "isolines.h"
#include "lone_search.h"
#include "mesh.h"
#include "thread_pool.h"
#include "unresolved_arrays.h"

namespace sb {

/// A contour edge seen from a point, with the change of depth complexity across it (see
/// depth_change in mesh.h) and its end points (canonical order, normalised coordinates).
struct ContourEdge {
    uint32_t edge;
    int32_t depth_change;
    Vec3 a, b;
};

/// Work counters of contour searches (summed over points).
struct ContourSearchStats {
    int64_t nodes_visited = 0;
    int64_t edges_tested = 0;
    int64_t nodes_projected_away = 0;  ///< nodes left out by a ProjectionCull
};

/// How strictly the half-space filter applies.
enum class HalfSpaceFilter {
    None,        ///< every contour edge
    Nodes,       ///< whole nodes below the plane are skipped; a caller that clips does the rest
    Exact,       ///< additionally every edge with both end points below the plane is left out
};

/// A cone of directions around the shade point (unit axis, half angle by its cosine and sine) in
/// which some integral other than the world's isolines (a lamp's) needs every contour edge: see
/// LampEdgeFilter in lights.h.
struct KeepCone {
    Vec3 axis;
    double cos_angle, sin_angle;
};

/// Leaves out nodes whose projection onto the octahedral map of `frame` lies strictly between two
/// u-isolines and off the line v = 0: their contour edges cross no isoline and not the anchor's
/// path, so they add nothing to the integral (an exact pruning, not an approximation).
struct ProjectionCull {
    Frame frame;
    const IsolineTable* isolines;
};

/// A box of shade points (normalised coordinates) searched at once, and for the half-space filter
/// the cone of their normals.
struct PointBox {
    Vec3 centre, half_extent;
    bool cull_below = false;    ///< leave out nodes that lie below the tangent plane of every point
    Vec3 mean_normal;           ///< unit; with cull_below
    double normal_spread = 0;   ///< max over the points of |normal - mean_normal|; with cull_below
    double max_distance = INFINITY;  ///< every point integrates within it: farther geometry can go
};

/// An edge whose contour status differs between points of a box: the record to test it at each
/// point with, depth change = -(sigma1 side(plane1) + sigma2 side(plane2)) where side is +1 when
/// plane_value >= 0 and -1 otherwise (a boundary edge has sigma2 = 0).
struct alignas(64) UnresolvedEdge {
    ContourEdge edge;  ///< depth_change unset
    Vec4 plane1, plane2;
    int32_t sigma1, sigma2;
};

/// Depth change of an unresolved edge at p: depth_change() of mesh.h on the record's planes.
inline int depth_change_at(const UnresolvedEdge& e, Vec3 p) {
    const int side1 = plane_value(e.plane1, p) >= 0.0 ? 1 : -1;
    const int side2 = plane_value(e.plane2, p) >= 0.0 ? 1 : -1;
    return -(e.sigma1 * side1 + e.sigma2 * side2);
}

/// What one search for a box of points leaves for each of its points to do.
///
/// An edge whose face planes all keep one side over the whole box has the same contour status at
/// every point of it: such edges are resolved once (the contours among them are `resolved`). The
/// others, whose planes pass through the box, are tested exactly at each point.
struct ContourCandidates {
    std::vector<ContourEdge> found;             ///< contour edges of every point in the box, resolved here
    std::vector<const ContourEdge*> resolved;   ///< all contour edges of every point in the box: found
                                                ///< here or in the candidates these were refined from
    std::vector<UnresolvedEdge> records;        ///< storage for the unresolved edges found here
    std::vector<const UnresolvedEdge*> unresolved;  ///< edges with one or two faces, to test per point:
                                                    ///< records here or in the candidates refined from
    std::vector<uint32_t> unresolved_special;   ///< non-manifold edges (indices into Mesh::special_edges)
    /// `unresolved` in single precision, for refining; after refine_candidates, only once
    /// ensure_arrays() has picked them from the parent's.
    UnresolvedArrays arrays;
    const UnresolvedArrays* parent_arrays = nullptr;  ///< where `picked` points, until then
    std::vector<uint32_t> picked;
    std::vector<float> codes;                   ///< scratch of refine_candidates

    void clear() {
        found.clear();
        resolved.clear();
        records.clear();
        unresolved.clear();
        unresolved_special.clear();
        arrays.reset(Vec3{});
        parent_arrays = nullptr;
        picked.clear();
    }
};

/// Makes `candidates.arrays` hold its unresolved edges, which refine_candidates() leaves to be
/// picked from the parent's (most refined candidates are never refined again). The parent's
/// arrays must still be alive.
inline void ensure_arrays(ContourCandidates& candidates) {
    if (candidates.parent_arrays == nullptr) return;
    candidates.arrays.assign_picked(*candidates.parent_arrays, candidates.picked);
    candidates.parent_arrays = nullptr;
}

/// Finds the contour edges of a mesh seen from a point.
class DualBvh {
public:
    /// Builds the tree over `edges`, the mesh's manifold edges (Mesh::dual_edges, handed over: the
    /// tree keeps their faces in its own form), on the threads of `pool`; the tree does not depend on
    /// their number. The mesh must outlive this object, and take on take_leaf_sources() before any
    /// other call.
    DualBvh(const Mesh& mesh, std::vector<DualEdge> edges, ThreadPool& pool);

    /// The mesh's index of each leaf edge, in leaf order (handed over, once, after construction).
    /// The mesh must number its edges so, leaf edge i as edge i and the special edges after them
    /// (renumber_edges in mesh.h), before any search: the tree reads a leaf edge's end points from
    /// Mesh::edges by its leaf index, and keeps no other record of them.
    std::vector<uint32_t> take_leaf_sources();

    /// Appends every contour edge of p (normalised coordinates): the manifold ones from the tree and
    /// the always-tested ones. `normal` is the half-space normal (unit length) unless filter is None.
    /// With a finite `max_distance`, nodes wholly outside the ball of that radius about p are
    /// skipped (a caller that clips edges to the ball does the rest).
    void find_contours(Vec3 p, Vec3 normal, HalfSpaceFilter filter, std::vector<ContourEdge>& out,
                       ContourSearchStats& stats, const ProjectionCull* projection_cull = nullptr,
                       double max_distance = INFINITY) const;

    /// The same result by testing every edge: the reference for tests and benchmarks.
    void find_contours_brute_force(Vec3 p, Vec3 normal, HalfSpaceFilter filter, std::vector<ContourEdge>& out,
                                   ContourSearchStats& stats) const;

    /// One walk for a whole box of points: fills `out` (cleared first) so that, for every point p in
    /// the box, the contour edges of p are `out.resolved` plus the unresolved candidates whose
    /// depth change at p (UnresolvedEdge, special_change) is non-zero; less, with
    /// box.cull_below, edges that lie wholly below p's tangent plane.
    void find_candidates(const PointBox& box, ContourCandidates& out, ContourSearchStats& stats) const;

    /// Candidates for a box inside the box `parent` was made for: fills `out` (cleared first) from
    /// parent's, with its unresolved edges tested again against `box` (so that fewer remain for
    /// each point to test) and, with box.cull_below, those that lie below every point's tangent
    /// plane left out; with `tighter_cone` (the box's normals spread much less than the parent's),
    /// the same for its resolved edges. `out` points into parent's storage, which must outlive it.
    /// parent.arrays must be ready (ensure_arrays).
    void refine_candidates(const ContourCandidates& parent, const PointBox& box, bool tighter_cone,
                           ContourCandidates& out) const;

    /// Lone points (see lone_search.h), up to kLonePacket at once: fills out[i] (cleared first) with
    /// every contour edge of points[i] that may add anything to its sweep at K = isolines.K (less
    /// edges that lie wholly below its tangent plane, with `tangent`; otherwise in the world frame,
    /// where every loop is tracked), the non-manifold ones included, and stats[i] with its counters.
    /// special_runs: special_edge_runs() of the mesh.
    void find_lone_contours(const LonePoint* points, size_t count, bool tangent, const IsolineTable& isolines,
                            const std::vector<SpecialEdgeRun>& special_runs, LoneSearchScratch& scratch,
                            std::vector<ContourEdge>* out,
                            LoneSearchStats* stats) const;

    /// Depth change at p of special edge `index` (into Mesh::special_edges); 0: not a contour edge.
    int special_change(uint32_t index, Vec3 p) const;

    /// Numberings of the mesh's faces and vertices in the order the tree's leaves first name them
    /// (the new index of each), so that a search reads the planes and end points of neighbouring
    /// edges from neighbouring memory; those of no manifold edge follow in their order.
    /// vertex_order() reads the edges' end points: only once the mesh has taken on take_leaf_sources().
    std::vector<uint32_t> face_order() const;
    std::vector<uint32_t> vertex_order() const;

    /// Takes on a renumbering of the mesh's faces (the new index of each old one) that the mesh has
    /// taken on too (renumber_mesh in mesh.h, which also renumbers the vertices the tree reads
    /// through Mesh::edges), and then computes the nodes' bounds, which read the planes and end
    /// points in that order (neighbouring edges' together), in blocks on `pool`. Once, after the
    /// mesh has taken on take_leaf_sources(): the tree is searchable from then on.
    void renumber(const std::vector<uint32_t>& new_face, ThreadPool& pool);

    /// Number of (4-wide) tree nodes.
    size_t node_count() const { return nodes_.size(); }

private:
    // A 4-wide node: the bounds of up to four children, structure of arrays, in float rounded
    // outwards. Each child has its own frame origin (about the centre of its edges): its dual box
    // holds the planes (n, d + n . origin), and f . (p, 1) = (n, d + n . o) . (p - o, 1).
    struct alignas(64) Node4 {
        float origin[3][4];       // frame origin per child
        float radius[4];          // primal bounding sphere about the origin
        float center[4][4];       // dual box centre [axis][child]
        float half_extent[4][4];  // dual box half extents [axis][child]
        float scale[4];           // max over axes of |centre| + half extent (bounds rounding in the test)
        uint32_t index[4];        // inner child: its Node4; leaf child: its first edge
        uint32_t count[4];        // leaf child: number of edges; inner child: 0; empty slot: kEmpty
    };
    static constexpr uint32_t kEmpty = 0xffffffffu;
    void test_special_edges(Vec3 p, Vec3 normal, HalfSpaceFilter filter, std::vector<ContourEdge>& out,
                            ContourSearchStats& stats) const;
    bool edge_below(uint32_t edge, Vec3 p, Vec3 n) const;
    void test_leaf_edge(uint32_t leaf_edge, Vec3 p, Vec3 normal, HalfSpaceFilter filter,
                        std::vector<ContourEdge>& out) const;
    ContourEdge contour(uint32_t edge, int change) const;
    ContourEdge leaf_contour(uint32_t leaf_edge, int change) const;
    // The record a search hands on for leaf edge `leaf_edge` (its depth change unset).
    UnresolvedEdge leaf_record(uint32_t leaf_edge) const;
    void search_candidates(const PointBox& box, ContourCandidates& out, ContourSearchStats& stats) const;
    // Fills the bounds of slot `slot` of `node` (and a leaf slot's leaf_ends_) from the leaf edges
    // [first, last) under it, once the mesh is numbered in leaf order.
    void fill_slot(Node4& node, int slot, uint32_t first, uint32_t last);
    // Fills leaf_ends_ for leaf edges [first, last) of a leaf with this origin and radius.
    void pack_leaf_ends(uint32_t first, uint32_t last, Vec3 origin, float radius);

    const Mesh& mesh_;
    std::vector<Node4> nodes_;
    // A manifold edge as the tree holds it, in leaf order (leaf edge i is Mesh::edges[i], which
    // holds its canonical end points): its two faces (Mesh::planes, numbered in space so that
    // neighbouring edges' planes lie together), the first face's orientation along the edge in bit
    // 31 (set: sigma1 = -1; the second face runs the other way, sigma2 = -sigma1).
    struct LeafEdge {
        uint32_t face1_and_sign;
        uint32_t face2;

        uint32_t face1() const { return face1_and_sign & 0x7fffffffu; }
        int sigma1() const { return (face1_and_sign >> 31) != 0 ? -1 : 1; }
    };
    static constexpr uint32_t kNegativeSigma = 0x80000000u;
    std::vector<LeafEdge> leaf_edges_;
    // The end points of each leaf edge (in leaf order) relative to its leaf's origin, in steps of
    // the leaf's radius / kEndStep rounded to nearest: each lies within sqrt(3) / 2 steps (and
    // an ulp) of where it decodes to. 6 bytes per edge that a lone point's leaf loop reads in order, to leave out
    // the edges that are quiet at the point without loading their faces and end points. A leaf's
    // edges come in blocks of kEndBlock (the last one shorter), each block stored as six planes
    // (a.x, a.y, a.z, b.x, b.y, b.z) of its m edges: component k of the block's edge j at byte
    // 6 first + k m + j, where first is the block's first edge, so that the packed test loads
    // each plane of a lane group whole instead of gathering every lane's bytes.
    static constexpr float kEndStep = 127.0f;
    static constexpr uint32_t kEndBlock = 8;   // edges per block (the packed test's lanes)
    static constexpr size_t kEndPadding = 8;   // unused bytes after the last, for a short block's lanes past its end
    std::vector<int8_t> leaf_ends_;
    // Until take_leaf_sources(): the mesh's index of each leaf edge (as build_mesh numbered them).
    std::vector<uint32_t> leaf_source_;

    // Canonical end points of leaf edge `leaf_edge` (Mesh::positions), once the mesh's edges are
    // numbered in leaf order.
    const std::array<uint32_t, 2>& leaf_vertices(uint32_t leaf_edge) const { return mesh_.edges[leaf_edge]; }

    // Asks for the planes of a leaf edge's faces (no effect on results).
    void prefetch_edge_data(const LeafEdge& e) const {
#if defined(__GNUC__) || defined(__clang__)
        __builtin_prefetch(&mesh_.planes[e.face1()]);
        __builtin_prefetch(&mesh_.planes[e.face2]);
#else
        (void)e;
#endif
    }

    // Depth change at p of a leaf edge: depth_change_at() of its record, from the mesh's planes.
    int leaf_change(const LeafEdge& e, Vec3 p) const {
        const int side1 = plane_value(mesh_.planes[e.face1()], p) >= 0.0 ? 1 : -1;
        const int side2 = plane_value(mesh_.planes[e.face2], p) >= 0.0 ? 1 : -1;
        return -e.sigma1() * (side1 - side2);
    }
};

}  // namespace sb
