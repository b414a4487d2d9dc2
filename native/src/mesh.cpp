#include "mesh.h"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <numeric>

#include "box.h"

namespace sb {
namespace {

// Welds vertices that sit at exactly the same position; returns input index -> welded index.
std::vector<uint32_t> weld(const double* v, int64_t n, std::vector<uint32_t>& representative) {
    std::vector<uint32_t> order(static_cast<size_t>(n));
    std::iota(order.begin(), order.end(), 0u);
    auto less = [v](uint32_t a, uint32_t b) {
        for (int k = 0; k < 3; ++k) {
            if (v[3 * a + k] < v[3 * b + k]) return true;
            if (v[3 * a + k] > v[3 * b + k]) return false;
        }
        return a < b;
    };
    auto same = [v](uint32_t a, uint32_t b) {
        return v[3 * a] == v[3 * b] && v[3 * a + 1] == v[3 * b + 1] && v[3 * a + 2] == v[3 * b + 2];
    };
    std::sort(order.begin(), order.end(), less);
    // Groups of equal positions; the smallest input index (first in each sorted group) represents it.
    std::vector<uint32_t> group_of(static_cast<size_t>(n));
    std::vector<uint32_t> group_rep;
    for (size_t i = 0; i < order.size(); ++i) {
        if (i == 0 || !same(order[i - 1], order[i])) group_rep.push_back(order[i]);
        group_of[order[i]] = uint32_t(group_rep.size() - 1);
    }
    // Number groups by their representative so the welded order follows the input order.
    std::vector<uint32_t> by_rep(group_rep.size());
    std::iota(by_rep.begin(), by_rep.end(), 0u);
    std::sort(by_rep.begin(), by_rep.end(), [&](uint32_t a, uint32_t b) { return group_rep[a] < group_rep[b]; });
    std::vector<uint32_t> rank(group_rep.size());
    representative.resize(group_rep.size());
    for (size_t r = 0; r < by_rep.size(); ++r) {
        rank[by_rep[r]] = uint32_t(r);
        representative[r] = group_rep[by_rep[r]];
    }
    std::vector<uint32_t> welded(static_cast<size_t>(n));
    for (int64_t i = 0; i < n; ++i) welded[size_t(i)] = rank[group_of[size_t(i)]];
    return welded;
}

// A face's side of an edge as its lower end point's bucket holds it, 8 bytes (three per face, the
// largest array of the build).
struct FaceSide {
    uint32_t higher;         // the edge's higher welded end point
    uint32_t face_and_sign;  // bit 31: the face runs against the canonical direction (sigma = -1)

    uint32_t face() const { return face_and_sign & 0x7fffffffu; }
    int32_t sigma() const { return (face_and_sign >> 31) != 0 ? -1 : 1; }
};

}  // namespace

namespace {

// Blocks of the renumbering's parallel passes.
constexpr int64_t kRenumberBlock = 1 << 16;

// Moves values[i] to values[new_index[i]] (a permutation) through a new array, on the pool: each
// value is written once, to its own place, so the result does not depend on the threads. One array
// at a time, so that the copy it holds on top of the scene is at most the largest of them.
template <class T, class Map>
void scatter(std::vector<T>& values, const std::vector<uint32_t>& new_index, Map map, ThreadPool& pool) {
    std::vector<T> moved(values.size());
    pool.parallel_for(0, int64_t(values.size()), kRenumberBlock, [&](int64_t begin, int64_t end, int) {
        for (int64_t i = begin; i < end; ++i) moved[new_index[size_t(i)]] = map(values[size_t(i)]);
    });
    values.swap(moved);
}

template <class T>
void scatter(std::vector<T>& values, const std::vector<uint32_t>& new_index, ThreadPool& pool) {
    scatter(values, new_index, [](const T& value) { return value; }, pool);
}

}  // namespace

Vec4 face_plane(Vec3 a, Vec3 b, Vec3 c) {
    const Vec3 n = cross(b - a, c - a);
    const Vec3 unit = n / std::sqrt(dot(n, n));
    return {unit.x, unit.y, unit.z, -dot(unit, a)};
}

void renumber_mesh(Mesh& mesh, const std::vector<uint32_t>& new_face, const std::vector<uint32_t>& new_vertex,
                   ThreadPool& pool) {
    // The planes are computed again in the new order (from the same vertices in the same order, so
    // bit for bit the same) rather than moved: the largest array then needs no second copy.
    mesh.planes = std::vector<Vec4>();
    scatter(mesh.positions, new_vertex, pool);
    scatter(mesh.representative, new_vertex, pool);
    scatter(mesh.faces, new_face, [&](const std::array<uint32_t, 3>& f) {
        return std::array<uint32_t, 3>{new_vertex[f[0]], new_vertex[f[1]], new_vertex[f[2]]};
    }, pool);
    scatter(mesh.face_input_index, new_face, pool);
    mesh.planes.resize(mesh.faces.size());
    pool.parallel_for(0, int64_t(mesh.faces.size()), kRenumberBlock, [&](int64_t begin, int64_t end, int) {
        for (int64_t f = begin; f < end; ++f) {
            const std::array<uint32_t, 3>& face = mesh.faces[size_t(f)];
            const std::vector<Vec3>& x = mesh.positions;
            mesh.planes[size_t(f)] = face_plane(x[face[0]], x[face[1]], x[face[2]]);
        }
    });
    for (EdgeFace& face : mesh.special_faces) face.face = new_face[face.face];
    for (DualEdge& edge : mesh.dual_edges) {
        edge.f1.face = new_face[edge.f1.face];
        edge.f2.face = new_face[edge.f2.face];
    }
    pool.parallel_for(0, int64_t(mesh.edges.size()), kRenumberBlock, [&](int64_t begin, int64_t end, int) {
        for (int64_t e = begin; e < end; ++e)
            for (uint32_t& v : mesh.edges[size_t(e)]) v = new_vertex[v];
    });
}

void renumber_edges(Mesh& mesh, const std::vector<uint32_t>& leading_edges, ThreadPool& pool) {
    const size_t leading = leading_edges.size();
    std::vector<std::array<uint32_t, 2>> edges(mesh.edges.size());
    pool.parallel_for(0, int64_t(leading), kRenumberBlock, [&](int64_t begin, int64_t end, int) {
        for (int64_t i = begin; i < end; ++i) edges[size_t(i)] = mesh.edges[leading_edges[size_t(i)]];
    });
    for (size_t s = 0; s < mesh.special_edges.size(); ++s) {
        edges[leading + s] = mesh.edges[mesh.special_edges[s]];
        mesh.special_edges[s] = uint32_t(leading + s);
    }
    mesh.edges.swap(edges);
}

bool build_mesh(const double* vertices, int64_t vertex_count, const int64_t* triangles,
                int64_t triangle_count, Mesh& mesh, std::string& error, ThreadPool& pool) {
    mesh = Mesh{};
    mesh.stats.input_vertices = vertex_count;
    mesh.stats.input_faces = triangle_count;
    if (vertex_count > int64_t(UINT32_MAX) / 2 || triangle_count > int64_t(UINT32_MAX) / 4) {
        error = "mesh too large: at most 2^31 vertices and 2^30 triangles";
        return false;
    }
    for (int64_t i = 0; i < 3 * vertex_count; ++i) {
        if (!std::isfinite(vertices[i])) {
            error = "vertices contain NaN or Inf (vertex " + std::to_string(i / 3) + ")";
            return false;
        }
    }
    for (int64_t i = 0; i < 3 * triangle_count; ++i) {
        if (triangles[i] < 0 || triangles[i] >= vertex_count) {
            error = "triangles: index " + std::to_string(triangles[i]) + " out of range [0, " +
                    std::to_string(vertex_count) + ") in triangle " + std::to_string(i / 3);
            return false;
        }
    }

    // Normalise with the bounds of the referenced vertices only: a stray unused vertex must not
    // cost the scene its precision.
    Box<3> bounds;
    for (int64_t i = 0; i < 3 * triangle_count; ++i) {
        const double* p = vertices + 3 * triangles[i];
        bounds.extend_point(std::array<double, 3>{p[0], p[1], p[2]});
    }
    if (!bounds.empty()) {
        mesh.centre = {bounds.center(0), bounds.center(1), bounds.center(2)};
        const double half = 0.5 * std::max({bounds.extent(0), bounds.extent(1), bounds.extent(2)});
        mesh.scale = half > 0.0 ? half : 1.0;
    }

    const std::vector<uint32_t> welded = weld(vertices, vertex_count, mesh.representative);
    mesh.positions.resize(mesh.representative.size());
    for (size_t w = 0; w < mesh.representative.size(); ++w) {
        const double* p = vertices + 3 * size_t(mesh.representative[w]);
        mesh.positions[w] = mesh.to_local({p[0], p[1], p[2]});
    }

    // Keep faces with three distinct welded vertices and a normal that is not lost to rounding:
    // decided in blocks on the pool, then each block writes its kept faces at its offset (so the
    // arrays are those of a loop over the triangles in order, on any thread count).
    auto welded_face = [&](int64_t t) -> std::array<uint32_t, 3> {
        return {welded[size_t(triangles[3 * t])], welded[size_t(triangles[3 * t + 1])],
                welded[size_t(triangles[3 * t + 2])]};
    };
    // Whether triangle t keeps a normal (its plane is face_plane's).
    auto kept_face = [&](const std::array<uint32_t, 3>& f) {
        if (f[0] == f[1] || f[1] == f[2] || f[2] == f[0]) return false;
        const Vec3 e1 = mesh.positions[f[1]] - mesh.positions[f[0]];
        const Vec3 e2 = mesh.positions[f[2]] - mesh.positions[f[0]];
        const Vec3 n = cross(e1, e2);
        const double n2 = dot(n, n);
        // sin(angle) below 1e-15: the three points are collinear up to rounding.
        return n2 > 1e-30 * dot(e1, e1) * dot(e2, e2);
    };
    constexpr int64_t kFaceBlock = 1 << 16;
    const int64_t block_count = (triangle_count + kFaceBlock - 1) / kFaceBlock;
    std::vector<size_t> block_start(size_t(block_count) + 1, 0);
    pool.parallel_for(0, block_count, 1, [&](int64_t block, int64_t, int) {
        size_t kept = 0;
        for (int64_t t = block * kFaceBlock; t < std::min(triangle_count, (block + 1) * kFaceBlock); ++t)
            kept += kept_face(welded_face(t));
        block_start[size_t(block) + 1] = kept;
    });
    for (size_t b = 0; b < size_t(block_count); ++b) block_start[b + 1] += block_start[b];
    const size_t kept_count = block_start.back();
    mesh.faces.resize(kept_count);
    mesh.face_input_index.resize(kept_count);
    mesh.planes.resize(kept_count);
    std::vector<double> block_plane_error(size_t(block_count), 0.0);
    pool.parallel_for(0, block_count, 1, [&](int64_t block, int64_t, int) {
        size_t at = block_start[size_t(block)];
        double worst = 0.0;
        for (int64_t t = block * kFaceBlock; t < std::min(triangle_count, (block + 1) * kFaceBlock); ++t) {
            const std::array<uint32_t, 3> f = welded_face(t);
            if (!kept_face(f)) continue;
            mesh.faces[at] = f;
            mesh.face_input_index[at] = uint32_t(t);
            mesh.planes[at] = face_plane(mesh.positions[f[0]], mesh.positions[f[1]], mesh.positions[f[2]]);
            worst = std::max(worst, plane_error(mesh.positions[f[0]], mesh.positions[f[1]], mesh.positions[f[2]]));
            ++at;
        }
        block_plane_error[size_t(block)] = worst;
    });
    for (double worst : block_plane_error) mesh.max_plane_error = std::max(mesh.max_plane_error, worst);
    mesh.stats.degenerate_faces = triangle_count - int64_t(kept_count);
    std::vector<char> referenced(mesh.positions.size(), 0);
    for (int64_t t = 0; t < 3 * triangle_count; ++t) referenced[welded[size_t(triangles[t])]] = 1;
    mesh.stats.welded_vertices = std::count(referenced.begin(), referenced.end(), char(1));
    mesh.stats.faces = int64_t(mesh.faces.size());

    // Edge adjacency: every face's sides bucketed by their lower end point (a counting sort), each
    // bucket ordered by (higher end point, face), which is the order of a sort by (lower, higher,
    // face) without its cost. A side's lower end point is the bucket it lies in.
    const size_t vertex_count_welded = mesh.positions.size();
    std::vector<uint32_t> bucket(vertex_count_welded + 2, 0);  // bucket[v]: first side of v, once filled
    auto lower_of = [&](uint32_t f, int k) { return std::min(mesh.faces[f][k], mesh.faces[f][(k + 1) % 3]); };
    for (uint32_t f = 0; f < mesh.faces.size(); ++f)
        for (int k = 0; k < 3; ++k) ++bucket[lower_of(f, k) + 2];
    for (size_t v = 2; v < bucket.size(); ++v) bucket[v] += bucket[v - 1];
    std::vector<FaceSide> sides(mesh.faces.size() * 3);
    for (uint32_t f = 0; f < mesh.faces.size(); ++f) {
        for (int k = 0; k < 3; ++k) {
            const uint32_t from = mesh.faces[f][k], to = mesh.faces[f][(k + 1) % 3];
            const uint32_t lo = std::min(from, to), hi = std::max(from, to);
            sides[bucket[lo + 1]++] = {hi, f | (from == lo ? 0u : 0x80000000u)};
        }
    }
    // Faces were visited in order, so each bucket is sorted by face; order it by the higher end
    // point, keeping that order among equals (an insertion sort for a vertex's few sides; a full
    // sort for the rare vertex of many).
    constexpr std::ptrdiff_t kInsertionSortLimit = 32;
    for (size_t v = 0; v < vertex_count_welded; ++v) {
        FaceSide* first = sides.data() + bucket[v];
        FaceSide* last = sides.data() + bucket[v + 1];
        if (last - first > kInsertionSortLimit) {
            std::sort(first, last, [](const FaceSide& a, const FaceSide& b) {
                return a.higher != b.higher ? a.higher < b.higher : a.face() < b.face();
            });
            continue;
        }
        for (FaceSide* i = first + 1; i < last; ++i) {
            const FaceSide side = *i;
            FaceSide* j = i;
            for (; j > first && (j - 1)->higher > side.higher; --j) *j = *(j - 1);
            *j = side;
        }
    }
    // Runs of sides with one edge: (v, sides[i].higher) within bucket v.
    auto for_each_edge = [&](auto&& visit) {
        for (uint32_t v = 0; v < vertex_count_welded; ++v)
            for (uint32_t i = bucket[v]; i < bucket[v + 1];) {
                uint32_t j = i;
                while (j < bucket[v + 1] && sides[j].higher == sides[i].higher) ++j;
                visit(v, i, j);
                i = j;
            }
    };
    size_t edge_count = 0, dual_count = 0;
    for_each_edge([&](uint32_t, uint32_t i, uint32_t j) {
        ++edge_count;
        dual_count += j - i == 2 && sides[i].sigma() == -sides[i + 1].sigma();
    });
    mesh.edges.reserve(edge_count);
    mesh.dual_edges.reserve(dual_count);
    mesh.special_offsets.push_back(0);
    for_each_edge([&](uint32_t v, uint32_t i, uint32_t j) {
        const uint32_t edge = uint32_t(mesh.edges.size());
        mesh.edges.push_back({v, sides[i].higher});
        const size_t count = j - i;
        if (count == 2 && sides[i].sigma() == -sides[i + 1].sigma()) {
            mesh.dual_edges.push_back({edge, {sides[i].face(), sides[i].sigma()},
                                       {sides[i + 1].face(), sides[i + 1].sigma()}});
        } else {
            if (count == 1) ++mesh.stats.boundary_edges;
            else if (count == 2) ++mesh.stats.miswound_edges;
            else ++mesh.stats.nonmanifold_edges;
            mesh.special_edges.push_back(edge);
            for (uint32_t r = i; r < j; ++r) mesh.special_faces.push_back({sides[r].face(), sides[r].sigma()});
            mesh.special_offsets.push_back(uint32_t(mesh.special_faces.size()));
        }
    });
    mesh.stats.edges = int64_t(mesh.edges.size());
    mesh.stats.dual_edges = int64_t(mesh.dual_edges.size());
    return true;
}

}  // namespace sb
