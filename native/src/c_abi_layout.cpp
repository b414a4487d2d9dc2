/// \file c_abi_layout.cpp
/// Prints the sizes and field offsets of the C ABI's structs (silhouette.h) as JSON, for
/// tests/test_abi_layout.py, which checks the Python binding's ctypes mirrors (addon/core.py,
/// addon/lights.py) against them. Not installed; built by that test.

#include <cstddef>
#include <cstdio>

#include "silhouette/silhouette.h"

namespace {

// Prints `"name": [offset, size]` of one field (a comma before all but the first).
#define SB_FIELD(type, name, first) \
    std::printf("%s\"%s\": [%zu, %zu]", (first) ? "" : ", ", #name, offsetof(type, name), sizeof(((type*)nullptr)->name))

void sb_light_layout() {
    std::printf("\"sb_light\": {\"size\": %zu, \"fields\": {", sizeof(sb_light));
    SB_FIELD(sb_light, kind, true);
    SB_FIELD(sb_light, flags, false);
    SB_FIELD(sb_light, radiance, false);
    SB_FIELD(sb_light, position, false);
    SB_FIELD(sb_light, direction, false);
    SB_FIELD(sb_light, axis_u, false);
    SB_FIELD(sb_light, axis_v, false);
    SB_FIELD(sb_light, radius, false);
    SB_FIELD(sb_light, spot_rows, false);
    SB_FIELD(sb_light, spot_cos_half, false);
    SB_FIELD(sb_light, spot_smooth, false);
    SB_FIELD(sb_light, spread_tan_half, false);
    SB_FIELD(sb_light, spread_normalisation, false);
    SB_FIELD(sb_light, first_vertex, false);
    SB_FIELD(sb_light, vertex_count, false);
    std::printf("}}");
}

void sb_status_layout() {
    std::printf("\"sb_status\": {\"size\": %zu, \"fields\": {", sizeof(sb_status));
    SB_FIELD(sb_status, code, true);
    SB_FIELD(sb_status, message, false);
    std::printf("}}");
}

void sb_scene_info_layout() {
    std::printf("\"sb_scene_info\": {\"size\": %zu, \"fields\": {", sizeof(sb_scene_info));
    SB_FIELD(sb_scene_info, input_vertices, true);
    SB_FIELD(sb_scene_info, input_faces, false);
    SB_FIELD(sb_scene_info, welded_vertices, false);
    SB_FIELD(sb_scene_info, faces, false);
    SB_FIELD(sb_scene_info, degenerate_faces, false);
    SB_FIELD(sb_scene_info, edges, false);
    SB_FIELD(sb_scene_info, dual_edges, false);
    SB_FIELD(sb_scene_info, boundary_edges, false);
    SB_FIELD(sb_scene_info, nonmanifold_edges, false);
    SB_FIELD(sb_scene_info, miswound_edges, false);
    SB_FIELD(sb_scene_info, dual_bvh_nodes, false);
    SB_FIELD(sb_scene_info, ray_bvh_nodes, false);
    SB_FIELD(sb_scene_info, centre, false);
    SB_FIELD(sb_scene_info, scale, false);
    std::printf("}}");
}

}  // namespace

int main() {
    std::printf("{");
    sb_light_layout();
    std::printf(", ");
    sb_status_layout();
    std::printf(", ");
    sb_scene_info_layout();
    std::printf("}\n");
    return 0;
}
