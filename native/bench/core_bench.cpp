// Developer benchmark of the core through its C ABI: loads an OBJ, adds a ground quad below it,
// samples shade points on the model's faces, and times sb_integrate (best of several runs, one
// thread). Deterministic workload, so it also serves instruction counting under callgrind:
//   valgrind --tool=callgrind --toggle-collect=sb_integrate core_bench model.obj 256 200
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "silhouette/silhouette.h"

int main(int argc, char** argv) {
    if (argc < 2) {
        std::fprintf(stderr, "usage: %s model.obj [resolution=256] [points=1000] [brute_force=0] [coherent=0] [patch=0]\n", argv[0]);
        return 2;
    }
    const int resolution = argc > 2 ? std::atoi(argv[2]) : 256;
    const int count = argc > 3 ? std::atoi(argv[3]) : 1000;
    const int brute_force = argc > 4 ? std::atoi(argv[4]) : 0;
    std::vector<double> v;
    std::vector<int64_t> f;
    std::ifstream in(argv[1]);
    std::string line;
    while (std::getline(in, line)) {
        std::istringstream s(line);
        std::string tag;
        s >> tag;
        if (tag == "v") {
            double x, y, z;
            s >> x >> y >> z;
            v.insert(v.end(), {x, y, z});
        } else if (tag == "f") {
            std::vector<int64_t> corner;
            std::string token;
            while (s >> token) corner.push_back(std::stoll(token.substr(0, token.find('/'))) - 1);
            for (size_t k = 1; k + 1 < corner.size(); ++k) f.insert(f.end(), {corner[0], corner[k], corner[k + 1]});
        }
    }
    const int64_t model_faces = int64_t(f.size() / 3);
    double lo[3] = {1e300, 1e300, 1e300}, hi[3] = {-1e300, -1e300, -1e300};
    for (size_t i = 0; i < v.size(); ++i) lo[i % 3] = std::min(lo[i % 3], v[i]), hi[i % 3] = std::max(hi[i % 3], v[i]);
    const double ext = std::max({hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]});
    const int64_t g = int64_t(v.size() / 3);  // ground quad at the lowest y, facing +y
    v.insert(v.end(), {lo[0] - ext, lo[1], lo[2] - ext, lo[0] - ext, lo[1], hi[2] + ext, hi[0] + ext, lo[1], hi[2] + ext,
                       hi[0] + ext, lo[1], lo[2] - ext});
    f.insert(f.end(), {g, g + 1, g + 2, g, g + 2, g + 3});

    sb_status status;
    sb_scene* scene = sb_scene_create(v.data(), int64_t(v.size() / 3), f.data(), int64_t(f.size() / 3), 0, &status);
    if (!scene) return std::fprintf(stderr, "%s\n", status.message), 1;
    sb_pool* pool = sb_pool_create(1, &status);
    sb_integrator* integrator = sb_integrator_create(scene, resolution, nullptr, 0, 0, brute_force, INFINITY, pool, &status);

    std::mt19937_64 rng(1);
    std::uniform_real_distribution<double> uniform(0.0, 1.0);
    std::vector<double> points, normals;
    // Optional patches, as a bake's texels come: groups of 64 points on the faces whose centroid lies
    // within `patch` * extent of a random seed face's (0: every point on a random face).
    const double patch = argc > 6 ? std::atof(argv[6]) : 0.0;
    std::vector<int64_t> near;
    for (int i = 0; i < count; ++i) {
        int64_t t = int64_t(uniform(rng) * model_faces);
        if (patch > 0) {
            if (i % 64 == 0) {
                near.clear();
                double c0[3];
                for (int k = 0; k < 3; ++k) c0[k] = (v[3 * f[3 * t] + k] + v[3 * f[3 * t + 1] + k] + v[3 * f[3 * t + 2] + k]) / 3;
                for (int64_t u = 0; u < model_faces; ++u) {
                    double d2 = 0;
                    for (int k = 0; k < 3; ++k) {
                        const double c = (v[3 * f[3 * u] + k] + v[3 * f[3 * u + 1] + k] + v[3 * f[3 * u + 2] + k]) / 3 - c0[k];
                        d2 += c * c;
                    }
                    if (d2 <= patch * patch * ext * ext) near.push_back(u);
                }
            }
            t = near[size_t(uniform(rng) * double(near.size()))];
        }
        const double* a = &v[3 * f[3 * t]];
        const double* b = &v[3 * f[3 * t + 1]];
        const double* c = &v[3 * f[3 * t + 2]];
        const double r1 = std::sqrt(uniform(rng)), r2 = uniform(rng);
        double n[3] = {(b[1] - a[1]) * (c[2] - a[2]) - (b[2] - a[2]) * (c[1] - a[1]),
                       (b[2] - a[2]) * (c[0] - a[0]) - (b[0] - a[0]) * (c[2] - a[2]),
                       (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])};
        const double len = std::sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
        for (int k = 0; k < 3; ++k) {
            n[k] /= len;
            points.push_back((1 - r1) * a[k] + r1 * (1 - r2) * b[k] + r1 * r2 * c[k] + 1e-6 * ext * n[k]);
            normals.push_back(n[k]);
        }
    }
    if (argc > 5 && std::atoi(argv[5])) {
        // Coherent order, as texels of a bake come: sort the points along a Morton curve.
        std::vector<std::pair<uint64_t, int>> keyed(static_cast<size_t>(count));
        for (int i = 0; i < count; ++i) {
            uint64_t key = 0;
            for (int k = 0; k < 3; ++k) {
                const uint64_t cell = uint64_t(std::clamp((points[3 * i + k] - lo[k]) / ext, 0.0, 0.999999) * 1024);
                for (int bit = 0; bit < 10; ++bit) key |= ((cell >> bit) & 1) << (3 * bit + k);
            }
            keyed[size_t(i)] = {key, i};
        }
        std::sort(keyed.begin(), keyed.end());
        std::vector<double> p2, n2;
        for (auto& [key, i] : keyed)
            for (int k = 0; k < 3; ++k) p2.push_back(points[3 * i + k]), n2.push_back(normals[3 * i + k]);
        points.swap(p2);
        normals.swap(n2);
    }
    if (std::getenv("SB_BENCH_SAME_POINT")) {
        // Every query at the first point: the trees' working set stays in cache.
        for (int i = 1; i < count; ++i)
            for (int k = 0; k < 3; ++k) points[3 * i + k] = points[k], normals[3 * i + k] = normals[k];
    }
    std::vector<double> geometry(size_t(count) * 4);
    std::vector<int32_t> stats(size_t(count) * SB_POINT_STATS_FIELDS);
    double best = 1e300;
    for (int run = 0; run < 3; ++run) {
        const auto t0 = std::chrono::steady_clock::now();
        sb_integrate(integrator, pool, count, points.data(), normals.data(), geometry.data(), nullptr, stats.data(), &status);
        best = std::min(best, std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
    }
    double contours = 0, nodes = 0, crossings = 0, ao = 0, tested = 0, cluster = 0, projected = 0;
    for (int i = 0; i < count; ++i) {
        contours += stats[SB_POINT_STATS_FIELDS * i];
        nodes += stats[SB_POINT_STATS_FIELDS * i + 1];
        crossings += stats[SB_POINT_STATS_FIELDS * i + 3];
        tested += stats[SB_POINT_STATS_FIELDS * i + 2];
        cluster += stats[SB_POINT_STATS_FIELDS * i + 7];
        projected += stats[SB_POINT_STATS_FIELDS * i + 8];
        ao += geometry[4 * i + 1] * normals[3 * i] + geometry[4 * i + 2] * normals[3 * i + 1] + geometry[4 * i + 3] * normals[3 * i + 2];
    }
    std::printf("K=%d: %.1f us/integral, contours %.0f, nodes %.0f, crossings %.0f, mean AO %.6f\n", resolution,
                best / count * 1e6, contours / count, nodes / count, crossings / count, ao / count / M_PI);
    if (SB_POINT_STATS_FIELDS > 7)
        std::printf("  per point: cluster %.1f, tested %.0f, projected %.0f\n", cluster / count, tested / count, projected / count);
    sb_integrator_destroy(integrator);
    sb_pool_destroy(pool);
    sb_scene_destroy(scene);
    return 0;
}
