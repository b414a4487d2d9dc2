#include "scene.h"

namespace sb {

std::unique_ptr<Scene> Scene::create(const double* vertices, int64_t vertex_count, const int64_t* triangles,
                                     int64_t triangle_count, int threads, std::string& error) {
    std::unique_ptr<Scene> scene(new Scene());
    ThreadPool pool(threads);
    if (!build_mesh(vertices, vertex_count, triangles, triangle_count, scene->mesh_, error, pool)) return nullptr;
    // The tree takes the manifold edges (it keeps them in its own form and order).
    scene->dual_bvh_ = std::make_unique<DualBvh>(scene->mesh_, std::move(scene->mesh_.dual_edges), pool);
    scene->mesh_.dual_edges = std::vector<DualEdge>();
    // Edges numbered as the leaves hold them (the tree reads a leaf edge's end points from the
    // mesh by its leaf index), then faces and vertices as the leaves name them: a search reads the
    // planes and end points of neighbouring edges together. The two namings are serial scans, side
    // by side; the vertex numbering reads the renumbered edges.
    renumber_edges(scene->mesh_, scene->dual_bvh_->take_leaf_sources(), pool);
    std::vector<uint32_t> face_order, vertex_order;
    pool.parallel_for(0, 2, 1, [&](int64_t which, int64_t, int) {
        if (which == 0) face_order = scene->dual_bvh_->face_order();
        else vertex_order = scene->dual_bvh_->vertex_order();
    });
    renumber_mesh(scene->mesh_, face_order, vertex_order, pool);
    scene->dual_bvh_->renumber(face_order, pool);
    scene->ray_bvh_ = std::make_unique<RayBvh>(scene->mesh_, pool);
    return scene;
}

}  // namespace sb
