// The C ABI: converts between handles and the C++ objects, validates arguments, and turns every
// exception into an sb_status so that nothing propagates across the boundary.

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <memory>
#include <new>
#include <string>
#include <vector>

#include "distance_bound.h"
#include "integrator.h"
#include "margin_walk.h"
#include "scene.h"
#include "silhouette/silhouette.h"
#include "surface_point.h"
#include "thread_pool.h"

#ifndef SB_VERSION_STRING
#define SB_VERSION_STRING "0.0.0"
#endif

struct sb_scene {
    std::unique_ptr<sb::Scene> scene;
};
struct sb_pool {
    std::unique_ptr<sb::ThreadPool> pool;
};
struct sb_integrator {
    const sb_scene* scene;
    std::unique_ptr<sb::Integrator> integrator;
};

namespace {

void set_status(sb_status* status, int32_t code, const std::string& message) {
    if (!status) return;
    status->code = code;
    std::snprintf(status->message, sizeof(status->message), "%s", message.c_str());
}

void clear_status(sb_status* status) { set_status(status, SB_OK, ""); }

// Runs `body`, mapping exceptions to status codes; returns whether it succeeded.
template <class Body>
bool guarded(sb_status* status, Body&& body) {
    try {
        clear_status(status);
        body();
        return status == nullptr || status->code == SB_OK;
    } catch (const std::bad_alloc&) {
        set_status(status, SB_OUT_OF_MEMORY, "out of memory");
    } catch (const std::exception& e) {
        set_status(status, SB_INTERNAL_ERROR, std::string("internal error: ") + e.what());
    } catch (...) {
        set_status(status, SB_INTERNAL_ERROR, "internal error");
    }
    return false;
}

bool require(bool condition, sb_status* status, const char* message) {
    if (!condition) set_status(status, SB_INVALID_ARGUMENT, message);
    return condition;
}

bool finite3(const double* v) { return std::isfinite(v[0]) && std::isfinite(v[1]) && std::isfinite(v[2]); }

sb::Vec3 vec3(const double* v) { return {v[0], v[1], v[2]}; }

// Checks one lamp and converts it; false with a message naming the lamp when it is unusable.
bool convert_light(const sb_light& in, int64_t index, const double* vertices, int64_t vertex_count, sb::Light& out,
                   std::string& error) {
    const std::string name = "light " + std::to_string(index) + ": ";
    auto fail = [&](const char* what) {
        error = name + what;
        return false;
    };
    if (in.kind < SB_LIGHT_DISTANT || in.kind > SB_LIGHT_POLYGON) return fail("unknown kind");
    if (in.flags & ~(SB_LIGHT_CAST_SHADOW | SB_LIGHT_TWO_SIDED | SB_LIGHT_SPOT | SB_LIGHT_SPREAD))
        return fail("unknown flags");
    const double* numbers[] = {in.radiance, in.position, in.direction, in.axis_u, in.axis_v};
    for (const double* v : numbers)
        if (!finite3(v)) return fail("contains NaN or Inf");
    for (double c : in.radiance)
        if (c < 0.0) return fail("radiance must not be negative");
    if (!std::isfinite(in.radius) || in.radius < 0.0) return fail("radius must be finite and >= 0");
    out = sb::Light{};
    out.kind = static_cast<sb::Light::Kind>(in.kind);
    out.cast_shadow = (in.flags & SB_LIGHT_CAST_SHADOW) != 0;
    out.two_sided = (in.flags & SB_LIGHT_TWO_SIDED) != 0;
    for (int c = 0; c < 3; ++c) out.radiance[c] = in.radiance[c];
    out.position = vec3(in.position);
    out.direction = vec3(in.direction);
    out.axis_u = vec3(in.axis_u);
    out.axis_v = vec3(in.axis_v);
    out.radius = in.radius;
    switch (in.kind) {
        case SB_LIGHT_DISTANT:
            if (!(sb::length(out.direction) > 0.0)) return fail("direction has zero length");
            if (in.radius > 1.5707963267948966 + 1e-12) return fail("the angular radius must be at most pi/2");
            break;
        case SB_LIGHT_RECTANGLE:
        case SB_LIGHT_ELLIPSE: {
            const double lu = sb::length(out.axis_u), lv = sb::length(out.axis_v);
            if (!(lu > 0.0 && lv > 0.0)) return fail("axis_u and axis_v must not be zero");
            if (std::fabs(sb::dot(out.axis_u, out.axis_v)) > 1e-9 * lu * lv) return fail("axis_u and axis_v must be orthogonal");
            if (!(sb::length(out.direction) > 0.0)) return fail("direction has zero length");
            break;
        }
        case SB_LIGHT_POLYGON: {
            if (in.vertex_count < 3) return fail("a polygon needs at least 3 vertices");
            if (in.first_vertex < 0 || in.first_vertex + in.vertex_count > vertex_count)
                return fail("its vertices are outside the vertex array");
            for (int64_t v = in.first_vertex; v < in.first_vertex + in.vertex_count; ++v) {
                if (!finite3(vertices + 3 * v)) return fail("a vertex contains NaN or Inf");
                out.vertices.push_back(vec3(vertices + 3 * v));
            }
            break;
        }
        default:
            break;
    }
    if (in.flags & SB_LIGHT_SPOT) {
        if (in.kind != SB_LIGHT_SPHERE && in.kind != SB_LIGHT_DISK) return fail("only sphere and disk lamps can be spots");
        for (int r = 0; r < 3; ++r)
            if (!finite3(in.spot_rows + 3 * r)) return fail("spot_rows contains NaN or Inf");
        if (!std::isfinite(in.spot_cos_half) || in.spot_cos_half < -1.0 || in.spot_cos_half > 1.0)
            return fail("spot_cos_half must be in [-1, 1]");
        if (std::isnan(in.spot_smooth)) return fail("spot_smooth is NaN");
        out.spot = true;
        out.spot_rows = {vec3(in.spot_rows), vec3(in.spot_rows + 3), vec3(in.spot_rows + 6)};
        out.spot_cos_half = in.spot_cos_half;
        out.spot_smooth = in.spot_smooth;
    }
    if (in.flags & SB_LIGHT_SPREAD) {
        if (in.kind != SB_LIGHT_RECTANGLE && in.kind != SB_LIGHT_ELLIPSE)
            return fail("only rectangle and ellipse lamps have a spread");
        if (!(in.spread_tan_half >= 0.0) || !(std::isfinite(in.spread_normalisation) && in.spread_normalisation >= 0.0))
            return fail("spread_tan_half and spread_normalisation must be >= 0");
        out.spread = true;
        out.spread_tan_half = in.spread_tan_half;
        out.spread_normalisation = in.spread_normalisation;
    }
    return true;
}

}  // namespace

extern "C" {

const char* sb_version(void) { return SB_VERSION_STRING; }

int32_t sb_abi_version(void) { return SB_ABI_VERSION; }

sb_scene* sb_scene_create(const double* vertices, int64_t vertex_count, const int64_t* triangles,
                          int64_t triangle_count, int32_t threads, sb_status* status) {
    sb_scene* handle = nullptr;
    guarded(status, [&] {
        if (!require(vertex_count >= 0 && triangle_count >= 0, status, "negative vertex or triangle count")) return;
        if (!require(vertex_count == 0 || vertices, status, "vertices is NULL")) return;
        if (!require(triangle_count == 0 || triangles, status, "triangles is NULL")) return;
        if (!require(threads >= 0 && threads <= 1024, status, "threads must be in [0, 1024]")) return;
        std::string error;
        auto scene = sb::Scene::create(vertices, vertex_count, triangles, triangle_count, threads, error);
        if (!scene) {
            set_status(status, SB_INVALID_ARGUMENT, error);
            return;
        }
        handle = new sb_scene{std::move(scene)};
    });
    return handle;
}

void sb_scene_destroy(sb_scene* scene) { delete scene; }

int32_t sb_scene_get_info(const sb_scene* scene, sb_scene_info* info, sb_status* status) {
    const bool ok = guarded(status, [&] {
        if (!require(scene && info, status, "scene or info is NULL")) return;
        const sb::Mesh& mesh = scene->scene->mesh();
        const sb::MeshStats& s = mesh.stats;
        *info = sb_scene_info{};
        info->input_vertices = s.input_vertices;
        info->input_faces = s.input_faces;
        info->welded_vertices = s.welded_vertices;
        info->faces = s.faces;
        info->degenerate_faces = s.degenerate_faces;
        info->edges = s.edges;
        info->dual_edges = s.dual_edges;
        info->boundary_edges = s.boundary_edges;
        info->nonmanifold_edges = s.nonmanifold_edges;
        info->miswound_edges = s.miswound_edges;
        info->dual_bvh_nodes = int64_t(scene->scene->dual_bvh().node_count());
        info->ray_bvh_nodes = int64_t(scene->scene->ray_bvh().node_count());
        info->centre[0] = mesh.centre.x;
        info->centre[1] = mesh.centre.y;
        info->centre[2] = mesh.centre.z;
        info->scale = mesh.scale;
    });
    return ok ? 0 : -1;
}

int64_t sb_scene_contour_edges(const sb_scene* scene, const double point[3], const double normal[3],
                               int32_t brute_force, double max_distance, int64_t* edge_vertices,
                               int32_t* depth_changes, int64_t capacity, sb_status* status) {
    int64_t total = -1;
    guarded(status, [&] {
        if (!require(scene && point, status, "scene or point is NULL")) return;
        if (!require(finite3(point) && (!normal || finite3(normal)), status, "point or normal is not finite")) return;
        if (!require(capacity <= 0 || (edge_vertices && depth_changes), status, "output arrays are NULL")) return;
        if (!require(max_distance > 0, status, "max_distance must be > 0 (INFINITY: unbounded)")) return;
        const sb::Mesh& mesh = scene->scene->mesh();
        const sb::Vec3 p = mesh.to_local({point[0], point[1], point[2]});
        sb::Vec3 n;
        if (normal) {
            n = {normal[0], normal[1], normal[2]};
            if (!require(sb::length(n) > 0, status, "normal has zero length")) return;
            n = sb::normalize(n);
        }
        std::vector<sb::ContourEdge> contours;
        sb::ContourSearchStats stats;
        const sb::HalfSpaceFilter filter = normal ? sb::HalfSpaceFilter::Exact : sb::HalfSpaceFilter::None;
        const double ball = max_distance / mesh.scale;
        if (brute_force) scene->scene->dual_bvh().find_contours_brute_force(p, n, filter, contours, stats);
        else scene->scene->dual_bvh().find_contours(p, n, filter, contours, stats, nullptr, ball);
        if (ball < INFINITY)
            contours.erase(std::remove_if(contours.begin(), contours.end(),
                                          [&](const sb::ContourEdge& e) { return !sb::segment_meets_ball(e.a, e.b, p, ball); }),
                           contours.end());
        for (int64_t i = 0; i < int64_t(contours.size()) && i < capacity; ++i) {
            const auto& e = mesh.edges[contours[size_t(i)].edge];
            edge_vertices[2 * i] = mesh.representative[e[0]];
            edge_vertices[2 * i + 1] = mesh.representative[e[1]];
            depth_changes[i] = contours[size_t(i)].depth_change;
        }
        total = int64_t(contours.size());
    });
    return total;
}

int64_t sb_scene_count_ray_crossings(const sb_scene* scene, const double origin[3], const double direction[3],
                                     double t_max, int32_t* ambiguous, sb_status* status) {
    int64_t count = -1;
    guarded(status, [&] {
        if (!require(scene && origin && direction, status, "scene, origin or direction is NULL")) return;
        if (!require(finite3(origin) && finite3(direction), status, "origin or direction is not finite")) return;
        const sb::Vec3 d = {direction[0], direction[1], direction[2]};
        if (!require(sb::length(d) > 0, status, "direction has zero length")) return;
        if (!require(t_max > 0, status, "t_max must be > 0 (INFINITY: unlimited)")) return;
        const sb::Mesh& mesh = scene->scene->mesh();
        // The direction is not normalised, so a world-space t is the same in normalised coordinates.
        const sb::RayCount r =
            scene->scene->ray_bvh().count_crossings(mesh.to_local({origin[0], origin[1], origin[2]}), d, t_max / mesh.scale);
        if (ambiguous) *ambiguous = r.ambiguous ? 1 : 0;
        count = r.crossings;
    });
    return count;
}

int64_t sb_scene_closest_hits(const sb_scene* scene, sb_pool* pool, int64_t count, const double* origins,
                              const double* directions, double max_distance, int64_t* triangles_out,
                              double* distances_out, double* barycentrics_out, sb_status* status) {
    int64_t hits = -1;
    guarded(status, [&] {
        if (!require(scene && pool, status, "scene or pool is NULL")) return;
        if (!require(count >= 0, status, "negative ray count")) return;
        if (!require(!std::isnan(max_distance), status, "max_distance is NaN")) return;
        if (count == 0) {
            hits = 0;
            return;
        }
        if (!require(origins && directions && triangles_out && distances_out && barycentrics_out, status,
                     "origins, directions or an output array is NULL"))
            return;
        for (int64_t i = 0; i < count; ++i) {
            if (!require(finite3(origins + 3 * i) && finite3(directions + 3 * i), status,
                         "origins or directions contain NaN or Inf"))
                return;
            const double* d = directions + 3 * i;
            if (!require(d[0] != 0 || d[1] != 0 || d[2] != 0, status, "directions contain a zero vector")) return;
        }
        const sb::Mesh& mesh = scene->scene->mesh();
        const sb::RayBvh& bvh = scene->scene->ray_bvh();
        // Normalised coordinates are world / scale, so a world distance is scale times a local one.
        const double t_max = (max_distance > 0 && std::isfinite(max_distance)) ? max_distance / mesh.scale : INFINITY;
        std::vector<int64_t> counted(size_t(pool->pool->size()), 0);
        pool->pool->parallel_for(0, count, 256, [&](int64_t begin, int64_t end, int worker) {
            for (int64_t i = begin; i < end; ++i) {
                const double* o = origins + 3 * i;
                sb::Vec3 d = {directions[3 * i], directions[3 * i + 1], directions[3 * i + 2]};
                d = sb::normalize(d);
                const sb::RayHit hit = bvh.closest_hit(mesh.to_local({o[0], o[1], o[2]}), d, t_max);
                double* bary = barycentrics_out + 3 * i;
                if (hit.face < 0) {
                    triangles_out[i] = -1;
                    distances_out[i] = 0.0;
                    bary[0] = bary[1] = bary[2] = 0.0;
                    continue;
                }
                triangles_out[i] = mesh.face_input_index[size_t(hit.face)];
                distances_out[i] = hit.t * mesh.scale;
                for (int k = 0; k < 3; ++k) bary[k] = hit.barycentric[k];
                ++counted[size_t(worker)];
            }
        });
        hits = 0;
        for (int64_t n : counted) hits += n;
    });
    return hits;
}

int64_t sb_scene_clear_lifts(const sb_scene* scene, sb_pool* pool, int64_t count, const double* surface_points,
                             const double* points, double* points_out, sb_status* status) {
    int64_t moved = -1;
    guarded(status, [&] {
        if (!require(scene && pool, status, "scene or pool is NULL")) return;
        if (!require(count >= 0, status, "negative point count")) return;
        if (count == 0) {
            moved = 0;
            return;
        }
        if (!require(surface_points && points && points_out, status, "surface_points, points or points_out is NULL"))
            return;
        for (int64_t i = 0; i < count; ++i) {
            if (!require(finite3(surface_points + 3 * i) && finite3(points + 3 * i), status,
                         "surface_points or points contain NaN or Inf"))
                return;
        }
        const sb::Mesh& mesh = scene->scene->mesh();
        const sb::RayBvh& bvh = scene->scene->ray_bvh();
        std::vector<int64_t> counted(size_t(pool->pool->size()), 0);
        std::vector<sb::SurfaceScratch> scratch(size_t(pool->pool->size()));
        pool->pool->parallel_for(0, count, 256, [&](int64_t begin, int64_t end, int worker) {
            for (int64_t i = begin; i < end; ++i) {
                const double* s = surface_points + 3 * i;
                const double* p = points + 3 * i;
                const sb::Vec3 lifted = {p[0], p[1], p[2]};
                const sb::Vec3 cleared = sb::clear_lift(mesh, bvh, {s[0], s[1], s[2]}, lifted, scratch[size_t(worker)]);
                if (cleared.x != lifted.x || cleared.y != lifted.y || cleared.z != lifted.z) ++counted[size_t(worker)];
                double* out = points_out + 3 * i;
                out[0] = cleared.x;
                out[1] = cleared.y;
                out[2] = cleared.z;
            }
        });
        moved = 0;
        for (int64_t n : counted) moved += n;
    });
    return moved;
}

sb_pool* sb_pool_create(int32_t threads, sb_status* status) {
    sb_pool* handle = nullptr;
    guarded(status, [&] {
        if (!require(threads <= 1024, status, "threads must be at most 1024")) return;
        handle = new sb_pool{std::make_unique<sb::ThreadPool>(threads)};
    });
    return handle;
}

void sb_pool_destroy(sb_pool* pool) { delete pool; }

int32_t sb_pool_size(const sb_pool* pool) { return pool ? pool->pool->size() : 0; }

namespace {

// sb_integrator_create and sb_integrator_create_lit.
sb_integrator* create_integrator(const sb_scene* scene, int32_t resolution, const float* environment,
                                 int32_t env_height, int32_t env_width, int32_t brute_force_contours,
                                 double max_distance, const sb_light* lights, int64_t light_count,
                                 const double* light_vertices, int64_t light_vertex_count, int32_t integrate_world,
                                 int32_t light_lines, int32_t sh_bands, sb_pool* pool, sb_status* status) {
    sb_integrator* handle = nullptr;
    guarded(status, [&] {
        if (!require(scene && pool, status, "scene or pool is NULL")) return;
        if (!require(resolution >= 2 && resolution <= 8192, status, "resolution must be in [2, 8192]")) return;
        if (environment) {
            if (!require(env_height >= 1 && env_width >= 1, status, "environment must be at least 1 x 1")) return;
            const int64_t values = int64_t(env_height) * env_width * 3;
            for (int64_t i = 0; i < values; ++i)
                if (!require(std::isfinite(environment[i]), status, "environment contains NaN or Inf")) return;
        }
        if (!require(max_distance > 0, status, "max_distance must be > 0 (INFINITY: unbounded)")) return;
        if (!require(!(environment && max_distance < INFINITY), status,
                     "max_distance bounds the geometry moments (AO, bent normal) of a uniform world only; "
                     "integrate an environment map unbounded")) return;
        if (!require(light_count >= 0 && light_vertex_count >= 0, status, "negative light or vertex count")) return;
        if (!require(light_count == 0 || lights, status, "lights is NULL")) return;
        if (!require(light_vertex_count == 0 || light_vertices, status, "light_vertices is NULL")) return;
        if (!require(light_lines >= 0 && light_lines <= 1024, status, "light_lines must be in [0, 1024]")) return;
        if (!require(sh_bands >= 2 && sh_bands <= SB_MAX_SH_BANDS, status, "sh_bands must be in [2, 16]")) return;
        std::vector<sb::Light> converted(static_cast<size_t>(light_count));
        for (int64_t i = 0; i < light_count; ++i) {
            std::string error;
            if (!convert_light(lights[i], i, light_vertices, light_vertex_count, converted[size_t(i)], error)) {
                set_status(status, SB_INVALID_ARGUMENT, error);
                return;
            }
        }
        sb::IntegratorSettings settings;
        settings.resolution = resolution;
        settings.brute_force_contours = brute_force_contours != 0;
        settings.max_distance = max_distance / scene->scene->mesh().scale;
        settings.integrate_world = integrate_world != 0;
        settings.light_lines = light_lines;
        settings.sh_bands = sh_bands;
        handle = new sb_integrator{scene, std::make_unique<sb::Integrator>(*scene->scene, settings, *pool->pool,
                                                                           environment, env_height, env_width,
                                                                           std::move(converted))};
    });
    return handle;
}

}  // namespace

sb_integrator* sb_integrator_create(const sb_scene* scene, int32_t resolution, const float* environment,
                                    int32_t env_height, int32_t env_width, int32_t brute_force_contours,
                                    double max_distance, sb_pool* pool, sb_status* status) {
    return create_integrator(scene, resolution, environment, env_height, env_width, brute_force_contours,
                             max_distance, nullptr, 0, nullptr, 0, 1, 0, 2, pool, status);
}

sb_integrator* sb_integrator_create_lit(const sb_scene* scene, int32_t resolution, const float* environment,
                                        int32_t env_height, int32_t env_width, int32_t brute_force_contours,
                                        const sb_light* lights, int64_t light_count, const double* light_vertices,
                                        int64_t light_vertex_count, int32_t integrate_world, int32_t light_lines,
                                        int32_t sh_bands, sb_pool* pool, sb_status* status) {
    return create_integrator(scene, resolution, environment, env_height, env_width, brute_force_contours, INFINITY,
                             lights, light_count, light_vertices, light_vertex_count, integrate_world, light_lines,
                             sh_bands, pool, status);
}

void sb_integrator_destroy(sb_integrator* integrator) { delete integrator; }

int32_t sb_integrate(const sb_integrator* integrator, sb_pool* pool, int64_t count, const double* points,
                     const double* normals, double* geometry_out, double* radiance_out, int32_t* stats_out,
                     sb_status* status) {
    return sb_integrate_lit(integrator, pool, count, points, normals, geometry_out, radiance_out, nullptr, stats_out,
                            status);
}

int32_t sb_integrate_lit(const sb_integrator* integrator, sb_pool* pool, int64_t count, const double* points,
                         const double* normals, double* geometry_out, double* radiance_out, double* lights_out,
                         int32_t* stats_out, sb_status* status) {
    return sb_integrate_sh(integrator, pool, count, points, normals, geometry_out, radiance_out, lights_out, nullptr,
                           nullptr, nullptr, stats_out, status);
}

int32_t sb_integrate_sh(const sb_integrator* integrator, sb_pool* pool, int64_t count, const double* points,
                        const double* normals, double* geometry_out, double* radiance_out, double* lights_out,
                        double* sh_geometry_out, double* sh_radiance_out, double* sh_lights_out, int32_t* stats_out,
                        sb_status* status) {
    return sb_integrate_exact(integrator, pool, count, points, normals, geometry_out, radiance_out, lights_out,
                              sh_geometry_out, sh_radiance_out, sh_lights_out, nullptr, nullptr, stats_out, status);
}

int32_t sb_integrate_exact(const sb_integrator* integrator, sb_pool* pool, int64_t count, const double* points,
                           const double* normals, double* geometry_out, double* radiance_out, double* lights_out,
                           double* sh_geometry_out, double* sh_radiance_out, double* sh_lights_out,
                           double* exact_moments_out, int32_t* contact_out, int32_t* stats_out,
                           sb_status* status) {
    const bool ok = guarded(status, [&] {
        if (exact_moments_out && integrator) {
            const sb::Integrator& core = *integrator->integrator;
            if (!require(!core.textured(), status,
                         "the exact strip rule (exact_moments_out) is the uniform world's: integrate without an "
                         "environment map")) return;
            if (!require(!core.bounded(), status, "the exact strip rule (exact_moments_out) is unbounded only")) return;
        }
        if (!require(integrator && pool, status, "integrator or pool is NULL")) return;
        if (!require(count >= 0, status, "negative point count")) return;
        if (count == 0) return;
        if (!require(points && normals && geometry_out, status, "points, normals or geometry_out is NULL")) return;
        for (int64_t i = 0; i < count; ++i) {
            if (!require(finite3(points + 3 * i), status, "points contain NaN or Inf")) return;
            if (!require(finite3(normals + 3 * i), status, "normals contain NaN or Inf")) return;
            const double* n = normals + 3 * i;
            if (!require(n[0] != 0 || n[1] != 0 || n[2] != 0, status, "normals contain a zero vector")) return;
        }
        if (lights_out)
            for (int64_t i = 0; i < count * SB_LIGHT_MOMENTS; ++i) lights_out[i] = 0.0;
        const int bands = integrator->integrator->sh_bands();
        if (sh_lights_out && bands > 2) std::fill_n(sh_lights_out, count * 3 * (bands * bands - 4), 0.0);
        if (sh_radiance_out && bands > 2 && !integrator->integrator->textured())
            std::fill_n(sh_radiance_out, count * 3 * (bands * bands - 4), 0.0);
        integrator->integrator->integrate(*pool->pool, count, points, normals, geometry_out, radiance_out, stats_out,
                                          contact_out, lights_out,
                                          {sh_geometry_out, sh_radiance_out, sh_lights_out, exact_moments_out});
    });
    return ok ? 0 : -1;
}

}  // extern "C"

int32_t sb_margin_walk(const uint8_t* covered, const int32_t* owner, int32_t width, int32_t height,
                       int32_t margin, uint8_t* direction_out, sb_status* status) {
    const bool ok = guarded(status, [&] {
        if (!require(covered && owner && direction_out, status, "covered, owner and direction_out are required"))
            return;
        if (!require(width > 0 && height > 0 && int64_t(width) * height < (int64_t(1) << 32), status,
                     "width and height must be positive, with fewer than 2^32 texels"))
            return;
        if (!require(margin >= 1 && margin <= 30000, status, "margin must be in [1, 30000]")) return;
        sb::margin_walk(covered, owner, width, height, margin, direction_out);
    });
    return ok ? 0 : -1;
}
