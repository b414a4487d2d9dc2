/// \file abi_driver.cpp
/// A client of the C ABI alone (silhouette.h, nothing of src/): it replays integration jobs from a
/// file and writes what the library returned, so the same jobs can be run by a Linux build and,
/// under wine, by a Windows build, and the results compared (tests/test_platform_builds.py; the jobs
/// are the closed-form and hard cases of the Python suite, written by tests/abi_driver_jobs.py).
///
///     abi_driver JOBS RESULTS
///
/// Both files are a magic word, a job count and per job a list of named arrays; each array is its
/// name (uint32 length, bytes), a type letter ('d' double, 'f' float, 'q' int64, 'i' int32, 's'
/// bytes), an int64 element count and the elements, little-endian. A job names its scene
/// ("vertices", "triangles"), its "operation" ("integrate" or "closest_hits") and that operation's
/// arguments; lamps come as one array per sb_light field ("light.kind", "light.radiance", ...,
/// "light.vertex_count", "light.vertices"), so the struct's layout is stated only in silhouette.h.
/// A failing call is recorded (its status code and message), not fatal: bad input is a case too.
/// Exit status: 0 when every job was replayed, 1 for an unreadable job file.

#include <silhouette/silhouette.h>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <map>
#include <stdexcept>
#include <string>
#include <vector>

namespace {

/// One named array of a job or a result.
struct Array {
    char type = 's';
    int64_t count = 0;
    std::vector<unsigned char> bytes;
};

using Record = std::map<std::string, Array>;

size_t element_size(char type) {
    switch (type) {
        case 'd': case 'q': return 8;
        case 'f': case 'i': return 4;
        case 's': return 1;
        default: throw std::runtime_error(std::string("unknown array type '") + type + "'");
    }
}

void read_exact(std::FILE* file, void* data, size_t size) {
    if (size && std::fread(data, 1, size, file) != size) throw std::runtime_error("job file ends early");
}

template <typename T> T read_value(std::FILE* file) {
    T value{};
    read_exact(file, &value, sizeof value);
    return value;
}

Record read_record(std::FILE* file) {
    Record record;
    const int64_t arrays = read_value<int64_t>(file);
    for (int64_t i = 0; i < arrays; ++i) {
        std::string name(read_value<uint32_t>(file), '\0');
        read_exact(file, name.data(), name.size());
        Array array;
        array.type = read_value<char>(file);
        array.count = read_value<int64_t>(file);
        if (array.count < 0) throw std::runtime_error("negative count of " + name);
        array.bytes.resize(size_t(array.count) * element_size(array.type));
        read_exact(file, array.bytes.data(), array.bytes.size());
        record[name] = std::move(array);
    }
    return record;
}

void write_record(std::FILE* file, const Record& record) {
    const int64_t arrays = int64_t(record.size());
    std::fwrite(&arrays, sizeof arrays, 1, file);
    for (const auto& [name, array] : record) {
        const uint32_t length = uint32_t(name.size());
        std::fwrite(&length, sizeof length, 1, file);
        std::fwrite(name.data(), 1, name.size(), file);
        std::fwrite(&array.type, 1, 1, file);
        std::fwrite(&array.count, sizeof array.count, 1, file);
        std::fwrite(array.bytes.data(), 1, array.bytes.size(), file);
    }
}

char type_of(const double*) { return 'd'; }
char type_of(const float*) { return 'f'; }
char type_of(const int64_t*) { return 'q'; }
char type_of(const int32_t*) { return 'i'; }
char type_of(const char*) { return 's'; }

/// The elements of `name` (empty when the job lacks it); throws when its type is not T's.
template <typename T> std::vector<T> get(const Record& job, const std::string& name) {
    const auto found = job.find(name);
    if (found == job.end()) return {};
    if (found->second.type != type_of(static_cast<const T*>(nullptr)))
        throw std::runtime_error("array " + name + " has type '" + found->second.type + "'");
    std::vector<T> values(size_t(found->second.count));
    if (!values.empty()) std::memcpy(values.data(), found->second.bytes.data(), found->second.bytes.size());
    return values;
}

template <typename T> T get_one(const Record& job, const std::string& name, T fallback) {
    const std::vector<T> values = get<T>(job, name);
    return values.empty() ? fallback : values[0];
}

template <typename T> void put(Record& result, const std::string& name, const T* data, size_t count) {
    Array array;
    array.type = type_of(data);
    array.count = int64_t(count);
    array.bytes.resize(count * sizeof(T));
    if (count) std::memcpy(array.bytes.data(), data, array.bytes.size());
    result[name] = std::move(array);
}

template <typename T> void put(Record& result, const std::string& name, const std::vector<T>& values) {
    put(result, name, values.data(), values.size());
}

void put_status(Record& result, const std::string& prefix, const sb_status& status) {
    put(result, prefix + "status", &status.code, 1);
    put(result, prefix + "message", status.message, std::strlen(status.message));
}

/// sb_light records from the job's per-field arrays (light.kind has one element per lamp).
std::vector<sb_light> lamps_of(const Record& job) {
    const std::vector<int32_t> kind = get<int32_t>(job, "light.kind"), flags = get<int32_t>(job, "light.flags");
    const size_t count = kind.size();
    std::vector<sb_light> lamps(count);
    const auto vectors = [&](const char* name, size_t width) {
        std::vector<double> values = get<double>(job, std::string("light.") + name);
        if (values.size() != count * width) throw std::runtime_error(std::string("light.") + name + ": wrong length");
        return values;
    };
    const std::vector<double> radiance = vectors("radiance", 3), position = vectors("position", 3),
                              direction = vectors("direction", 3), axis_u = vectors("axis_u", 3),
                              axis_v = vectors("axis_v", 3), radius = vectors("radius", 1),
                              spot_rows = vectors("spot_rows", 9), spot_cos_half = vectors("spot_cos_half", 1),
                              spot_smooth = vectors("spot_smooth", 1), spread_tan = vectors("spread_tan_half", 1),
                              spread_norm = vectors("spread_normalisation", 1);
    const std::vector<int64_t> vertex_count = get<int64_t>(job, "light.vertex_count");
    if (flags.size() != count || vertex_count.size() != count) throw std::runtime_error("light arrays disagree");
    int64_t first = 0;
    for (size_t i = 0; i < count; ++i) {
        sb_light& lamp = lamps[i];
        lamp.kind = kind[i];
        lamp.flags = flags[i];
        for (int k = 0; k < 3; ++k) {
            lamp.radiance[k] = radiance[3 * i + k];
            lamp.position[k] = position[3 * i + k];
            lamp.direction[k] = direction[3 * i + k];
            lamp.axis_u[k] = axis_u[3 * i + k];
            lamp.axis_v[k] = axis_v[3 * i + k];
        }
        lamp.radius = radius[i];
        for (int k = 0; k < 9; ++k) lamp.spot_rows[k] = spot_rows[9 * i + k];
        lamp.spot_cos_half = spot_cos_half[i];
        lamp.spot_smooth = spot_smooth[i];
        lamp.spread_tan_half = spread_tan[i];
        lamp.spread_normalisation = spread_norm[i];
        lamp.first_vertex = first;
        lamp.vertex_count = vertex_count[i];
        first += vertex_count[i];
    }
    return lamps;
}

void integrate(const Record& job, const sb_scene* scene, sb_pool* pool, Record& result) {
    const std::vector<double> points = get<double>(job, "points"), normals = get<double>(job, "normals");
    const std::vector<float> environment = get<float>(job, "environment");
    const std::vector<int32_t> shape = get<int32_t>(job, "environment_shape");
    const int32_t resolution = get_one<int32_t>(job, "resolution", 64);
    const int32_t brute_force = get_one<int32_t>(job, "brute_force", 0);
    const bool lit = get_one<int32_t>(job, "lit", 0) != 0;
    const double max_distance = get_one<double>(job, "max_distance", INFINITY);
    const int64_t count = int64_t(points.size() / 3);
    const float* map = environment.empty() ? nullptr : environment.data();
    const int32_t height = shape.size() == 2 ? shape[0] : 0, width = shape.size() == 2 ? shape[1] : 0;

    sb_status status{};
    sb_integrator* integrator = nullptr;
    std::vector<sb_light> lamps;
    std::vector<double> lamp_vertices;
    if (lit) {
        lamps = lamps_of(job);
        lamp_vertices = get<double>(job, "light.vertices");
        integrator = sb_integrator_create_lit(scene, resolution, map, height, width, brute_force, lamps.data(),
                                              int64_t(lamps.size()), lamp_vertices.empty() ? nullptr
                                                                                          : lamp_vertices.data(),
                                              int64_t(lamp_vertices.size() / 3),
                                              get_one<int32_t>(job, "integrate_world", 1),
                                              get_one<int32_t>(job, "light_lines", 0), 2, pool, &status);
    } else {
        integrator = sb_integrator_create(scene, resolution, map, height, width, brute_force, max_distance, pool,
                                          &status);
    }
    put_status(result, "integrator_", status);
    if (!integrator) return;
    std::vector<double> geometry(size_t(count) * 4), radiance(size_t(count) * SB_RADIANCE_MOMENTS),
        lights(size_t(count) * SB_LIGHT_MOMENTS);
    std::vector<int32_t> stats(size_t(count) * SB_POINT_STATS_FIELDS);
    status = sb_status{};
    if (lit)
        sb_integrate_lit(integrator, pool, count, points.data(), normals.data(), geometry.data(),
                         map ? radiance.data() : nullptr, lights.data(), stats.data(), &status);
    else
        sb_integrate(integrator, pool, count, points.data(), normals.data(), geometry.data(),
                     map ? radiance.data() : nullptr, stats.data(), &status);
    put_status(result, "integrate_", status);
    put(result, "geometry", geometry);
    if (map) put(result, "radiance", radiance);
    if (lit) put(result, "lights", lights);
    put(result, "stats", stats);

    // Again with the contact flags alone (no counters): the flags are stats' moved_off_face, and
    // the moments those of the call above, bit for bit.
    std::vector<double> contact_geometry(geometry.size()), contact_radiance(radiance.size()),
        contact_lights(lights.size());
    std::vector<int32_t> contact(static_cast<size_t>(count));
    status = sb_status{};
    sb_integrate_exact(integrator, pool, count, points.data(), normals.data(), contact_geometry.data(),
                       map ? contact_radiance.data() : nullptr, lit ? contact_lights.data() : nullptr, nullptr,
                       nullptr, nullptr, nullptr, contact.data(), nullptr, &status);
    sb_integrator_destroy(integrator);
    put_status(result, "contact_", status);
    put(result, "contact", contact);
    put(result, "contact_geometry", contact_geometry);
    if (map) put(result, "contact_radiance", contact_radiance);
    if (lit) put(result, "contact_lights", contact_lights);
}

void closest_hits(const Record& job, const sb_scene* scene, sb_pool* pool, Record& result) {
    const std::vector<double> origins = get<double>(job, "origins"), directions = get<double>(job, "directions");
    const int64_t count = int64_t(origins.size() / 3);
    std::vector<int64_t> triangles(static_cast<size_t>(count));
    std::vector<double> distances(static_cast<size_t>(count)), barycentrics(static_cast<size_t>(count) * 3);
    sb_status status{};
    const int64_t hits = sb_scene_closest_hits(scene, pool, count, origins.data(), directions.data(),
                                               get_one<double>(job, "max_distance", 0.0), triangles.data(),
                                               distances.data(), barycentrics.data(), &status);
    put_status(result, "hits_", status);
    put(result, "hit_count", &hits, 1);
    put(result, "triangle", triangles);
    put(result, "distance", distances);
    put(result, "barycentric", barycentrics);
}

Record replay(const Record& job) {
    Record result;
    const std::vector<char> name = get<char>(job, "name");
    put(result, "name", name);
    const std::vector<double> vertices = get<double>(job, "vertices");
    const std::vector<int64_t> triangles = get<int64_t>(job, "triangles");
    sb_status status{};
    sb_scene* scene = sb_scene_create(vertices.data(), int64_t(vertices.size() / 3), triangles.data(),
                                      int64_t(triangles.size() / 3), 0, &status);
    put_status(result, "scene_", status);
    if (!scene) return result;
    sb_scene_info info{};
    status = sb_status{};
    if (sb_scene_get_info(scene, &info, &status) == 0) {
        const int64_t counts[] = {info.input_vertices, info.input_faces, info.welded_vertices, info.faces,
                                  info.degenerate_faces, info.edges, info.dual_edges, info.boundary_edges,
                                  info.nonmanifold_edges, info.miswound_edges, info.dual_bvh_nodes,
                                  info.ray_bvh_nodes};
        put(result, "scene_counts", counts, sizeof counts / sizeof counts[0]);
        const double frame[] = {info.centre[0], info.centre[1], info.centre[2], info.scale};
        put(result, "scene_frame", frame, 4);
    }
    status = sb_status{};
    sb_pool* pool = sb_pool_create(get_one<int32_t>(job, "threads", 1), &status);
    if (pool) {
        const int32_t threads = sb_pool_size(pool);
        put(result, "threads", &threads, 1);
        const std::vector<char> operation = get<char>(job, "operation");
        const std::string op(operation.begin(), operation.end());
        if (op == "integrate") integrate(job, scene, pool, result);
        else if (op == "closest_hits") closest_hits(job, scene, pool, result);
        else throw std::runtime_error("unknown operation '" + op + "'");
        sb_pool_destroy(pool);
    }
    put_status(result, "pool_", status);
    sb_scene_destroy(scene);
    return result;
}

}  // namespace

int main(int argc, char** argv) {
    if (argc != 3) {
        std::fprintf(stderr, "usage: abi_driver JOBS RESULTS\n");
        return 2;
    }
    std::FILE* in = std::fopen(argv[1], "rb");
    std::FILE* out = in ? std::fopen(argv[2], "wb") : nullptr;
    if (!in || !out) {
        std::fprintf(stderr, "abi_driver: cannot open %s\n", in ? argv[2] : argv[1]);
        return 1;
    }
    try {
        char magic[8];
        read_exact(in, magic, sizeof magic);
        if (std::memcmp(magic, "SBJOBS01", 8) != 0) throw std::runtime_error("not a job file (magic)");
        const int64_t jobs = read_value<int64_t>(in);
        std::fwrite("SBRSLT01", 1, 8, out);
        std::fwrite(&jobs, sizeof jobs, 1, out);
        for (int64_t i = 0; i < jobs; ++i) write_record(out, replay(read_record(in)));
    } catch (const std::exception& error) {
        std::fprintf(stderr, "abi_driver: %s\n", error.what());
        std::fclose(in);
        std::fclose(out);
        return 1;
    }
    std::fclose(in);
    const bool written = std::fclose(out) == 0;
    std::printf("abi_driver: %s %s\n", sb_version(), written ? "replayed every job" : "could not write results");
    return written ? 0 : 1;
}
