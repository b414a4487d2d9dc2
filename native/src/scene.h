#pragma once
/// \file scene.h
/// A scene: the preprocessed occluder mesh with its two acceleration structures.

#include <memory>
#include <string>

#include "dual_bvh.h"
#include "mesh.h"
#include "ray_bvh.h"

namespace sb {

/// Occluder geometry ready for visibility queries. Immutable after construction, so any number of
/// threads may query it at once.
class Scene {
public:
    /// Builds a scene on `threads` threads (<= 0: all cores); on failure returns null and sets
    /// error. The scene is the same, byte for byte, on any number of threads.
    static std::unique_ptr<Scene> create(const double* vertices, int64_t vertex_count, const int64_t* triangles,
                                         int64_t triangle_count, int threads, std::string& error);

    const Mesh& mesh() const { return mesh_; }
    const DualBvh& dual_bvh() const { return *dual_bvh_; }
    const RayBvh& ray_bvh() const { return *ray_bvh_; }

private:
    Scene() = default;
    Mesh mesh_;
    std::unique_ptr<DualBvh> dual_bvh_;
    std::unique_ptr<RayBvh> ray_bvh_;
};

}  // namespace sb
