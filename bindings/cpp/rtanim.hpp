// rtanim.hpp: header-only C++17 wrapper over the rtanim C API (rtanim.h).
//
// - rtanim::Context owns an RtaContext (move-only; the destructor frees it).
// - Every call whose C status is not RTA_OK throws rtanim::Error, which carries the status and
//   the library's message (rta_last_error). Destructors never throw.
// - Objects and instances are the typed ids ObjectId and InstanceId; rays and hits are the C
//   structs RtaRay / RtaHit / RtaPacket / RtaPacketHit, unchanged.
// - Semantics (matrix layout, frames, threading) are those of rtanim.h: edits take effect at
//   end_frame(); the const tracing members may be called from any number of threads at once.
#ifndef RTANIM_HPP
#define RTANIM_HPP

#include "rtanim.h"

#include <array>
#include <cstddef>
#include <cstdint>
#include <iterator>
#include <limits>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

namespace rtanim {

// ----- enums, ids, matrices ------------------------------------------------------------------

enum class Accel : uint32_t {
    Auto = RTA_ACCEL_AUTO,
    Bvh = RTA_ACCEL_BVH,
    KdTree = RTA_ACCEL_KDTREE,
    Grid = RTA_ACCEL_GRID,
};

enum class Motion : uint32_t {
    Static = RTA_MOTION_STATIC,          // built once; rejects update_vertices
    Deformable = RTA_MOTION_DEFORMABLE,  // refitted after update_vertices
    Dynamic = RTA_MOTION_DYNAMIC,        // rebuilt after update_vertices
};

// An object id. Default-constructed: RTA_INVALID_ID.
struct ObjectId {
    RtaObjectId value = RTA_INVALID_ID;
    constexpr bool valid() const noexcept { return value != RTA_INVALID_ID; }
    friend constexpr bool operator==(ObjectId a, ObjectId b) noexcept { return a.value == b.value; }
    friend constexpr bool operator!=(ObjectId a, ObjectId b) noexcept { return a.value != b.value; }
};

// An instance id. Default-constructed: RTA_INVALID_ID.
struct InstanceId {
    RtaInstanceId value = RTA_INVALID_ID;
    constexpr bool valid() const noexcept { return value != RTA_INVALID_ID; }
    friend constexpr bool operator==(InstanceId a, InstanceId b) noexcept { return a.value == b.value; }
    friend constexpr bool operator!=(InstanceId a, InstanceId b) noexcept { return a.value != b.value; }
};

// The ids a hit reports (invalid for a miss).
constexpr bool is_hit(const RtaHit& h) noexcept { return h.instance_id != RTA_INVALID_ID; }
constexpr ObjectId object_of(const RtaHit& h) noexcept { return ObjectId{h.object_id}; }
constexpr InstanceId instance_of(const RtaHit& h) noexcept { return InstanceId{h.instance_id}; }

// 3x4 row-major; the translation is in m[3], m[7], m[11].
using Matrix = std::array<float, 12>;

constexpr Matrix identity_matrix() noexcept { return Matrix{1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0}; }

// ----- errors --------------------------------------------------------------------------------

constexpr const char* status_name(RtaStatus s) noexcept {
    switch (s) {
        case RTA_OK: return "RTA_OK";
        case RTA_ERROR_INVALID_ARGUMENT: return "RTA_ERROR_INVALID_ARGUMENT";
        case RTA_ERROR_INVALID_OPERATION: return "RTA_ERROR_INVALID_OPERATION";
        case RTA_ERROR_OUT_OF_MEMORY: return "RTA_ERROR_OUT_OF_MEMORY";
        case RTA_ERROR_UNKNOWN_ID: return "RTA_ERROR_UNKNOWN_ID";
        case RTA_ERROR_INTERNAL: return "RTA_ERROR_INTERNAL";
    }
    return "RTA_ERROR_(unknown)";
}

// A failed call. status() is the C status, message() the library's message (rta_last_error)
// verbatim, call() the C function that failed; what() is "call: message (STATUS)".
//
// Two cases have no C status of their own: rta_context_new failing (NULL) is reported as
// RTA_ERROR_INVALID_ARGUMENT with the message of rta_last_error(NULL), and the wrapper's own
// argument checks (a flat float array whose size is not a multiple of 3, more than 2^32-1
// elements, a packet over RTA_PACKET_MAX rays) throw RTA_ERROR_INVALID_ARGUMENT before any C call.
class Error : public std::runtime_error {
public:
    Error(RtaStatus status, const std::string& message, const char* call)
        : std::runtime_error(std::string(call) + ": " + message + " (" + status_name(status) + ")"),
          status_(status),
          message_(message),
          call_(call) {}

    RtaStatus status() const noexcept { return status_; }
    const std::string& message() const noexcept { return message_; }
    const char* call() const noexcept { return call_; }

private:
    RtaStatus status_;
    std::string message_;
    const char* call_;
};

// The library's version, "MAJOR.MINOR.PATCH" (compare with the RTA_VERSION_* macros).
inline std::string version() { return rta_version(); }

// ----- contiguous ranges ---------------------------------------------------------------------

namespace detail {

inline uint32_t to_u32(std::size_t n, const char* call, const char* what) {
    if (n > std::numeric_limits<uint32_t>::max())
        throw Error(RTA_ERROR_INVALID_ARGUMENT, std::string(what) + " exceeds 2^32-1", call);
    return static_cast<uint32_t>(n);
}

template <class R>
using element_t = std::remove_cv_t<std::remove_reference_t<decltype(*std::data(std::declval<const R&>()))>>;

// True for S[3] and std::array<S, 3>: element types laid out as exactly three S.
template <class E, class S>
constexpr bool is_triple_v = std::is_same_v<E, S[3]> || std::is_same_v<E, std::array<S, 3>>;

// A contiguous range (anything with std::data and std::size: std::vector, std::array, C arrays,
// spans) of S, S[3] or std::array<S, 3> seen as a flat array of S: returns the pointer and the
// number of triples.
template <class S, class R>
std::pair<const S*, uint32_t> triples(const R& r, const char* call, const char* what) {
    using E = element_t<R>;
    static_assert(std::is_same_v<E, S> || is_triple_v<E, S>,
                  "range elements must be S, S[3] or std::array<S, 3>");
    const std::size_t n = std::size(r);
    if constexpr (std::is_same_v<E, S>) {
        if (n % 3 != 0)
            throw Error(RTA_ERROR_INVALID_ARGUMENT,
                        std::string(what) + ": flat array size " + std::to_string(n) +
                            " is not a multiple of 3",
                        call);
        return {std::data(r), to_u32(n / 3, call, what)};
    } else {
        static_assert(sizeof(E) == 3 * sizeof(S), "triples must be packed");
        return {n ? reinterpret_cast<const S*>(std::data(r)) : nullptr, to_u32(n, call, what)};
    }
}

}  // namespace detail

// ----- the context ---------------------------------------------------------------------------

class Context {
public:
    // build_threads: threads of the context's own build pool (0: one per core).
    explicit Context(uint32_t build_threads = 0) : ctx_(rta_context_new(build_threads)) {
        if (!ctx_) throw Error(RTA_ERROR_INVALID_ARGUMENT, rta_last_error(nullptr), "rta_context_new");
    }
    ~Context() { rta_context_free(ctx_); }

    Context(const Context&) = delete;
    Context& operator=(const Context&) = delete;
    Context(Context&& o) noexcept : ctx_(std::exchange(o.ctx_, nullptr)) {}
    Context& operator=(Context&& o) noexcept {
        if (this != &o) {
            rta_context_free(ctx_);
            ctx_ = std::exchange(o.ctx_, nullptr);
        }
        return *this;
    }

    // The C handle (NULL after a move), for calls the wrapper lacks. Still owned by *this.
    RtaContext* get() const noexcept { return ctx_; }
    explicit operator bool() const noexcept { return ctx_ != nullptr; }

    // Message of this thread's last failed call through this context ("" if none).
    std::string last_error() const { return rta_last_error(ctx_); }

    // --- objects

    ObjectId begin_object(Accel accel = Accel::Auto, Motion motion = Motion::Static) {
        ObjectId id;
        check(rta_begin_object(ctx_, static_cast<RtaAccel>(accel), static_cast<RtaMotion>(motion),
                               &id.value),
              "rta_begin_object");
        return id;
    }

    // Appends triangles to the open object: xyz holds 3 * vertex_count floats, indices
    // 3 * triangle_count indices into this call's vertices.
    void push_triangles(const float* xyz, uint32_t vertex_count, const uint32_t* indices,
                        uint32_t triangle_count) {
        check(rta_push_triangles(ctx_, xyz, vertex_count, indices, triangle_count),
              "rta_push_triangles");
    }

    // The same with ranges: vertices of float (flat), float[3] or std::array<float, 3>;
    // indices of uint32_t (flat), uint32_t[3] or std::array<uint32_t, 3>.
    template <class Vertices, class Indices>
    void push_triangles(const Vertices& vertices, const Indices& indices) {
        auto v = detail::triples<float>(vertices, "rta_push_triangles", "vertices");
        auto t = detail::triples<uint32_t>(indices, "rta_push_triangles", "indices");
        push_triangles(v.first, v.second, t.first, t.second);
    }

    // Closes the open object and builds its acceleration structure.
    void end_object() { check(rta_end_object(ctx_), "rta_end_object"); }

    // begin_object + push_triangles + end_object. If pushing or building fails, the half-made
    // object is closed and deleted before the error propagates, so no object is left open.
    ObjectId add_mesh(const float* xyz, uint32_t vertex_count, const uint32_t* indices,
                      uint32_t triangle_count, Accel accel = Accel::Auto,
                      Motion motion = Motion::Static) {
        const ObjectId id = begin_object(accel, motion);
        try {
            push_triangles(xyz, vertex_count, indices, triangle_count);
            end_object();
        } catch (...) {
            rta_end_object(ctx_);  // statuses ignored: best-effort cleanup
            rta_delete_object(ctx_, id.value);
            throw;
        }
        return id;
    }

    template <class Vertices, class Indices>
    ObjectId add_mesh(const Vertices& vertices, const Indices& indices, Accel accel = Accel::Auto,
                      Motion motion = Motion::Static) {
        auto v = detail::triples<float>(vertices, "rta_push_triangles", "vertices");
        auto t = detail::triples<uint32_t>(indices, "rta_push_triangles", "indices");
        return add_mesh(v.first, v.second, t.first, t.second, accel, motion);
    }

    // New positions for all vertices of a deformable or dynamic object (push order), applied
    // at the next end_frame().
    void update_vertices(ObjectId object, const float* xyz, uint32_t vertex_count) {
        check(rta_update_vertices(ctx_, object.value, xyz, vertex_count), "rta_update_vertices");
    }

    template <class Vertices>
    void update_vertices(ObjectId object, const Vertices& vertices) {
        auto v = detail::triples<float>(vertices, "rta_update_vertices", "vertices");
        update_vertices(object, v.first, v.second);
    }

    // Deletes an object and its instances from the next frame on.
    void delete_object(ObjectId object) {
        check(rta_delete_object(ctx_, object.value), "rta_delete_object");
    }

    // --- the matrix stack (operations post-multiply, as in OpenGL)

    void load_identity() { check(rta_load_identity(ctx_), "rta_load_identity"); }
    void load_matrix(const Matrix& m) { check(rta_load_matrix(ctx_, m.data()), "rta_load_matrix"); }
    void mult_matrix(const Matrix& m) { check(rta_mult_matrix(ctx_, m.data()), "rta_mult_matrix"); }
    void translate(float x, float y, float z) { check(rta_translate(ctx_, x, y, z), "rta_translate"); }
    void rotate(float degrees, float ax, float ay, float az) {
        check(rta_rotate(ctx_, degrees, ax, ay, az), "rta_rotate");
    }
    void scale(float x, float y, float z) { check(rta_scale(ctx_, x, y, z), "rta_scale"); }
    void push_matrix() { check(rta_push_matrix(ctx_), "rta_push_matrix"); }
    void pop_matrix() { check(rta_pop_matrix(ctx_), "rta_pop_matrix"); }

    // --- instances

    // Places an object with the current matrix, visible from the next frame on.
    InstanceId instantiate(ObjectId object) {
        InstanceId id;
        check(rta_instantiate(ctx_, object.value, &id.value), "rta_instantiate");
        return id;
    }
    void set_transform(InstanceId instance, const Matrix& m) {
        check(rta_set_transform(ctx_, instance.value, m.data()), "rta_set_transform");
    }
    void remove_instance(InstanceId instance) {
        check(rta_remove_instance(ctx_, instance.value), "rta_remove_instance");
    }

    // Commits the edits made since the last frame.
    void end_frame() { check(rta_end_frame(ctx_), "rta_end_frame"); }

    // --- tracing (the last committed frame; thread-safe)

    void trace(const RtaRay* rays, RtaHit* hits, std::size_t count, uint32_t flags = 0) const {
        check(rta_trace(ctx_, rays, hits, count, flags), "rta_trace");
    }
    std::vector<RtaHit> trace(const std::vector<RtaRay>& rays, uint32_t flags = 0) const {
        std::vector<RtaHit> hits(rays.size());
        trace(rays.data(), hits.data(), rays.size(), flags);
        return hits;
    }

    // occluded[i] is 1 if anything lies within ray i's (tnear, tfar), else 0.
    void occluded(const RtaRay* rays, uint8_t* occluded, std::size_t count, uint32_t flags = 0) const {
        check(rta_occluded(ctx_, rays, occluded, count, flags), "rta_occluded");
    }
    std::vector<uint8_t> occluded(const std::vector<RtaRay>& rays, uint32_t flags = 0) const {
        std::vector<uint8_t> occ(rays.size());
        occluded(rays.data(), occ.data(), rays.size(), flags);
        return occ;
    }

    // Packets: entries 0..packet.count of the results are written.
    void trace_packet(const RtaPacket& packet, RtaPacketHit& out) const {
        check(rta_trace_packet(ctx_, &packet, &out), "rta_trace_packet");
    }
    void occluded_packet(const RtaPacket& packet, std::array<uint8_t, RTA_PACKET_MAX>& out) const {
        check(rta_occluded_packet(ctx_, &packet, out.data()), "rta_occluded_packet");
    }

private:
    void check(RtaStatus s, const char* call) const {
        if (s != RTA_OK) throw Error(s, rta_last_error(ctx_), call);
    }

    RtaContext* ctx_;
};

// Pushes the matrix stack on construction and pops it on destruction (never throws; a pop that
// fails because the scope's entry was already popped is ignored).
class MatrixScope {
public:
    explicit MatrixScope(Context& ctx) : ctx_(ctx.get()) { ctx.push_matrix(); }
    ~MatrixScope() { rta_pop_matrix(ctx_); }
    MatrixScope(const MatrixScope&) = delete;
    MatrixScope& operator=(const MatrixScope&) = delete;

private:
    RtaContext* ctx_;
};

// ----- packet helpers ------------------------------------------------------------------------

// Packs rays[0..count) (1..RTA_PACKET_MAX) into a packet; flags: RTA_PACKET_COMMON_ORIGIN or 0.
inline void make_packet(const RtaRay* rays, std::size_t count, RtaPacket& out, uint32_t flags = 0) {
    if (count > RTA_PACKET_MAX)
        throw Error(RTA_ERROR_INVALID_ARGUMENT,
                    std::to_string(count) + " rays exceed RTA_PACKET_MAX", "rtanim::make_packet");
    out.count = static_cast<uint32_t>(count);
    out.flags = flags;
    for (std::size_t i = 0; i < count; ++i) {
        const RtaRay& r = rays[i];
        out.org_x[i] = r.org_x;
        out.org_y[i] = r.org_y;
        out.org_z[i] = r.org_z;
        out.dir_x[i] = r.dir_x;
        out.dir_y[i] = r.dir_y;
        out.dir_z[i] = r.dir_z;
        out.tnear[i] = r.tnear;
        out.tfar[i] = r.tfar;
    }
}

// Lane i of a packet result as an RtaHit.
inline RtaHit hit_at(const RtaPacketHit& h, std::size_t i) {
    return RtaHit{h.t[i],    h.u[i],       h.v[i],         h.ng_x[i],        h.ng_y[i],
                  h.ng_z[i], h.prim_id[i], h.object_id[i], h.instance_id[i]};
}

}  // namespace rtanim

#endif  // RTANIM_HPP
