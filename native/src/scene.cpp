#include "scene.h"

namespace sb {

std::unique_ptr<Scene> Scene::create(const double* vertices, int64_t vertex_count, const int64_t* triangles,
                                     int64_t triangle_count, std::string& error) {
    std::unique_ptr<Scene> scene(new Scene());
    if (!build_mesh(vertices, vertex_count, triangles, triangle_count, scene->mesh_, error)) return nullptr;
    scene->dual_bvh_ = std::make_unique<DualBvh>(scene->mesh_);
    scene->ray_bvh_ = std::make_unique<RayBvh>(scene->mesh_);
    return scene;
}

}  // namespace sb
