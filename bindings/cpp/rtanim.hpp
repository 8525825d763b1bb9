// rtanim.hpp: header-only C++17 wrapper over the rtanim C API (rtanim.h).
//
// - rtanim::Context owns an RtaContext (move-only; the destructor frees it). rtanim::Object and
//   rtanim::Instance (from Context::create_object / create_instance) own an object or an
//   instance of it the same way: their destructors delete / remove it.
// - Every call whose C status is not RTA_OK throws rtanim::Error, which carries the status and
//   the library's message (rta_last_error). Destructors never throw.
// - Objects and instances are the typed ids ObjectId and InstanceId (or the owning handles,
//   which convert to them); rays and hits are the C structs RtaRay / RtaHit / RtaPacket /
//   RtaPacketHit, unchanged.
// - Calls taking an array take an rtanim::span<T> (pointer and size; made from std::vector,
//   std::array, C arrays, {pointer, size}, and std::span under C++20) or the pointer+count form.
// - Every function of rtanim.h has a wrapper here (scripts/check-packaging.sh checks it).
// - Semantics (matrix layout, frames, threading) are those of rtanim.h: edits take effect at
//   end_frame(); the const tracing members may be called from any number of threads at once.
// - Callbacks (Context::set_filter, Context::set_error_callback) are C++ callables that the
//   Context stores until it is destroyed. An exception thrown by one never crosses into C: it
//   is caught, and rethrown by the wrapper member whose C call ran the callable (see there).
#ifndef RTANIM_HPP
#define RTANIM_HPP

#include "rtanim.h"

#include <array>
#include <cassert>
#include <cstddef>
#include <cstdint>
#include <exception>
#include <functional>
#include <iterator>
#include <limits>
#include <memory>
#include <mutex>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>
#if __cplusplus >= 202002L
#include <span>
#endif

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

// How an object's structure is built (RTA_BUILD_*); each engine accepts only its own builders.
enum class Build : uint32_t {
    Default = RTA_BUILD_DEFAULT,
    SweepSah = RTA_BUILD_SWEEP_SAH,            // BVH
    BinnedSah = RTA_BUILD_BINNED_SAH,          // BVH
    SpatialMedian = RTA_BUILD_SPATIAL_MEDIAN,  // BVH
    Morton = RTA_BUILD_MORTON,                 // BVH
    KdExactSah = RTA_BUILD_KD_EXACT_SAH,       // kd-tree
    KdBinnedSah = RTA_BUILD_KD_BINNED_SAH,     // kd-tree
    GridBounds = RTA_BUILD_GRID_BOUNDS,        // grid
    GridOverlap = RTA_BUILD_GRID_OVERLAP,      // grid
};

// How an object's structure follows update_vertices (RTA_UPDATE_*).
enum class Update : uint32_t {
    Default = RTA_UPDATE_DEFAULT,
    Refit = RTA_UPDATE_REFIT,
    Rebuild = RTA_UPDATE_REBUILD,
    RefitOrRebuild = RTA_UPDATE_REFIT_OR_REBUILD,
    AsyncRebuild = RTA_UPDATE_ASYNC_REBUILD,
};

// Traversal options of a grid object (RTA_GRID_*), combined with |.
enum class GridFlags : uint32_t {
    None = 0,
    Macrocells = RTA_GRID_MACROCELLS,
    Mailbox = RTA_GRID_MAILBOX,
    Default = RTA_GRID_DEFAULT,
};
constexpr GridFlags operator|(GridFlags a, GridFlags b) noexcept {
    return static_cast<GridFlags>(static_cast<uint32_t>(a) | static_cast<uint32_t>(b));
}
constexpr GridFlags operator&(GridFlags a, GridFlags b) noexcept {
    return static_cast<GridFlags>(static_cast<uint32_t>(a) & static_cast<uint32_t>(b));
}

// rta_object_built_so_far: nodes and triangle references built so far.
struct BuiltSoFar {
    uint64_t nodes = 0;
    uint64_t triangle_refs = 0;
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

// ----- callbacks -----------------------------------------------------------------------------

// The ray mask of unmasked tracing: rays of this mask see every instance whose mask is not 0.
constexpr uint32_t mask_all = 0xFFFFFFFFu;

// A hit filter (Context::set_filter): true accepts the candidate hit. `ray` is the ray as
// traced, in world space, with tfar set to the candidate's distance. Called from every thread
// that traces, concurrently, possibly more than once per candidate.
using FilterFunction = std::function<bool(const RtaRay& ray, const RtaHit& hit)>;

// An error callback (Context::set_error_callback): the status and message of a failed call.
using ErrorFunction = std::function<void(RtaStatus status, const std::string& message)>;

namespace detail {

// What a filter threw during the tracing call in progress on this thread. The tracing
// members install one per C call (saving the outer one: a filter may trace); a C call made
// directly, through Context::get(), has none.
struct CallScope {
    std::exception_ptr error;
    CallScope* outer;

    static CallScope*& current() noexcept {
        static thread_local CallScope* scope = nullptr;
        return scope;
    }
    CallScope() noexcept : outer(current()) { current() = this; }
    ~CallScope() { current() = outer; }
    CallScope(const CallScope&) = delete;
    CallScope& operator=(const CallScope&) = delete;
};

// What the error callable threw during the failing C call that just returned on this thread;
// check() throws it in place of rtanim::Error.
inline std::exception_ptr& pending_error() noexcept {
    static thread_local std::exception_ptr pending;
    return pending;
}

// For the calls whose status is ignored (destructors, cleanup): forget what their error
// callable threw, or a later failing call would throw it.
inline void drop_pending_error() noexcept { pending_error() = nullptr; }

// noexcept: std::terminate rather than unwinding into C, should the catch-all ever not catch.
inline uint32_t filter_trampoline(void* user, const RtaRay* ray, const RtaHit* hit) noexcept {
    CallScope* scope = CallScope::current();
    if (scope && scope->error) return 0;  // the call throws anyway: no point calling again
    try {
        return (*static_cast<const FilterFunction*>(user))(*ray, *hit) ? 1u : 0u;
    } catch (...) {
        // Rejected; the tracing member rethrows it (a direct C call just loses it).
        if (scope) scope->error = std::current_exception();
        return 0;
    }
}

inline void error_trampoline(void* user, RtaStatus status, const char* message) noexcept {
    try {
        (*static_cast<const ErrorFunction*>(user))(status, std::string(message ? message : ""));
    } catch (...) {
        std::exception_ptr& pending = pending_error();
        if (!pending) pending = std::current_exception();  // the first one: the callable's own
    }
}

// The callables a Context handed to the library. Each stays until the Context is destroyed:
// a frame committed with a filter may be traced, on another thread, after it is replaced.
struct Callbacks {
    std::mutex mutex;
    std::vector<std::unique_ptr<FilterFunction>> filters;
    std::vector<std::unique_ptr<ErrorFunction>> error_callbacks;
};

}  // namespace detail

// ----- contiguous ranges ---------------------------------------------------------------------

namespace detail {

// True when a pointer to E can stand for a pointer to T (same type, T at most more const):
// the test std::span uses, so that a span<const float> never views doubles.
template <class E, class T>
constexpr bool compatible_v = std::is_convertible_v<E (*)[], T (*)[]>;

template <class C, class T, class = void>
struct is_range_of : std::false_type {};
template <class C, class T>
struct is_range_of<C, T,
                   std::void_t<decltype(std::data(std::declval<C&>())), decltype(std::size(std::declval<C&>()))>>
    : std::bool_constant<compatible_v<std::remove_pointer_t<decltype(std::data(std::declval<C&>()))>, T>> {};

}  // namespace detail

// A view of `size()` contiguous T (pointer and count), for the calls that take arrays. Made
// from {pointer, count}, C arrays, std::array, std::vector and any contiguous range with
// std::data/std::size (std::span included); span<const T> also from const containers. It does
// not own its elements: they must outlive the call it is passed to.
template <class T>
class span {
public:
    using element_type = T;
    using value_type = std::remove_cv_t<T>;
    using size_type = std::size_t;
    using pointer = T*;
    using iterator = T*;

    constexpr span() noexcept = default;
    constexpr span(T* data, std::size_t size) noexcept : data_(data), size_(size) {}
    template <std::size_t N>
    constexpr span(T (&array)[N]) noexcept : data_(array), size_(N) {}
    template <class C, class = std::enable_if_t<!std::is_array_v<std::remove_reference_t<C>> &&
                                                 detail::is_range_of<std::remove_reference_t<C>, T>::value>>
    constexpr span(C&& range) noexcept(noexcept(std::data(range)) && noexcept(std::size(range)))
        : data_(std::data(range)), size_(std::size(range)) {}
    // span<const T> from span<T>.
    template <class U, class = std::enable_if_t<!std::is_same_v<U, T> && detail::compatible_v<U, T>>>
    constexpr span(span<U> other) noexcept : data_(other.data()), size_(other.size()) {}

#if __cplusplus >= 202002L
    template <class U, std::size_t E, class = std::enable_if_t<detail::compatible_v<U, T>>>
    constexpr span(std::span<U, E> s) noexcept : data_(s.data()), size_(s.size()) {}
    constexpr operator std::span<T>() const noexcept { return std::span<T>(data_, size_); }
#endif

    constexpr T* data() const noexcept { return data_; }
    constexpr std::size_t size() const noexcept { return size_; }
    constexpr bool empty() const noexcept { return size_ == 0; }
    constexpr T* begin() const noexcept { return data_; }
    constexpr T* end() const noexcept { return data_ + size_; }
    constexpr T& operator[](std::size_t i) const noexcept { return assert(i < size_), data_[i]; }

private:
    T* data_ = nullptr;
    std::size_t size_ = 0;
};

namespace detail {

inline void check(RtaContext* ctx, RtaStatus s, const char* call) {
    if (s == RTA_OK) return;
    if (std::exception_ptr e = std::exchange(pending_error(), nullptr)) std::rethrow_exception(e);
    throw Error(s, rta_last_error(ctx), call);
}

// check() for a tracing call run under `scope`: a filter's exception first, then the status.
inline void check_traced(RtaContext* ctx, CallScope& scope, RtaStatus s, const char* call) {
    if (scope.error) {
        drop_pending_error();
        std::rethrow_exception(scope.error);
    }
    check(ctx, s, call);
}

inline void check_fits(std::size_t have, std::size_t need, const char* call, const char* what) {
    if (have < need)
        throw Error(RTA_ERROR_INVALID_ARGUMENT,
                    std::string(what) + " holds " + std::to_string(have) + " elements for " +
                        std::to_string(need) + " rays",
                    call);
}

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

// ----- owning handles of objects and instances -------------------------------------------------

// Owns an object of a context: the destructor deletes it (rta_delete_object) with its
// instances, ignoring errors (an id deleted already, say; such a failure still sets this
// thread's rta_last_error). Move-only; converts to ObjectId for every Context call.
//
// It holds the context's C handle, so moving the rtanim::Context keeps it valid, but it must
// not outlive the context itself: destroy (or release()) it before the Context goes.
class Object {
public:
    Object() noexcept = default;
    // Adopts `id` of the context `ctx` (the C handle, Context::get()).
    Object(RtaContext* ctx, ObjectId id) noexcept : ctx_(ctx), id_(id) {}
    ~Object() { reset(); }

    Object(const Object&) = delete;
    Object& operator=(const Object&) = delete;
    Object(Object&& o) noexcept : ctx_(std::exchange(o.ctx_, nullptr)), id_(std::exchange(o.id_, ObjectId{})) {}
    Object& operator=(Object&& o) noexcept {
        if (this != &o) {
            reset();
            ctx_ = std::exchange(o.ctx_, nullptr);
            id_ = std::exchange(o.id_, ObjectId{});
        }
        return *this;
    }

    ObjectId id() const noexcept { return id_; }
    operator ObjectId() const noexcept { return id_; }
    explicit operator bool() const noexcept { return id_.valid(); }
    RtaContext* context() const noexcept { return ctx_; }

    // Gives up ownership: the object stays in the scene; returns its id.
    ObjectId release() noexcept {
        ctx_ = nullptr;
        return std::exchange(id_, ObjectId{});
    }
    // Deletes the object now (if any); the handle is empty afterwards.
    void reset() noexcept {
        if (ctx_ && id_.valid() && rta_delete_object(ctx_, id_.value) != RTA_OK) detail::drop_pending_error();
        ctx_ = nullptr;
        id_ = ObjectId{};
    }

private:
    RtaContext* ctx_ = nullptr;
    ObjectId id_;
};

// Owns an instance: the destructor removes it (rta_remove_instance), ignoring errors (its
// object was deleted already, which removed it). Move-only; converts to InstanceId. Like
// Object, it must not outlive its context.
class Instance {
public:
    Instance() noexcept = default;
    Instance(RtaContext* ctx, InstanceId id) noexcept : ctx_(ctx), id_(id) {}
    ~Instance() { reset(); }

    Instance(const Instance&) = delete;
    Instance& operator=(const Instance&) = delete;
    Instance(Instance&& o) noexcept
        : ctx_(std::exchange(o.ctx_, nullptr)), id_(std::exchange(o.id_, InstanceId{})) {}
    Instance& operator=(Instance&& o) noexcept {
        if (this != &o) {
            reset();
            ctx_ = std::exchange(o.ctx_, nullptr);
            id_ = std::exchange(o.id_, InstanceId{});
        }
        return *this;
    }

    InstanceId id() const noexcept { return id_; }
    operator InstanceId() const noexcept { return id_; }
    explicit operator bool() const noexcept { return id_.valid(); }
    RtaContext* context() const noexcept { return ctx_; }

    InstanceId release() noexcept {
        ctx_ = nullptr;
        return std::exchange(id_, InstanceId{});
    }
    void reset() noexcept {
        if (ctx_ && id_.valid() && rta_remove_instance(ctx_, id_.value) != RTA_OK) detail::drop_pending_error();
        ctx_ = nullptr;
        id_ = InstanceId{};
    }

private:
    RtaContext* ctx_ = nullptr;
    InstanceId id_;
};

// ----- the context ---------------------------------------------------------------------------

class Context {
public:
    // build_threads: threads of the context's own build pool (0: one per core).
    explicit Context(uint32_t build_threads = 0)
        : callbacks_(std::make_unique<detail::Callbacks>()), ctx_(rta_context_new(build_threads)) {
        if (!ctx_) throw Error(RTA_ERROR_INVALID_ARGUMENT, rta_last_error(nullptr), "rta_context_new");
    }
    // Frees the context first: only then can no frame call the stored callables.
    ~Context() { rta_context_free(ctx_); }

    Context(const Context&) = delete;
    Context& operator=(const Context&) = delete;
    // The callables move along on the heap, so the pointers the library holds stay valid.
    Context(Context&& o) noexcept
        : callbacks_(std::move(o.callbacks_)), ctx_(std::exchange(o.ctx_, nullptr)) {}
    Context& operator=(Context&& o) noexcept {
        if (this != &o) {
            rta_context_free(ctx_);
            ctx_ = std::exchange(o.ctx_, nullptr);
            callbacks_ = std::move(o.callbacks_);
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

    // The same with views: 3 floats per vertex, 3 indices per triangle (sizes must be
    // multiples of 3), e.g. push_triangles({xyz, 9}, {idx, 3}).
    void push_triangles(span<const float> xyz, span<const uint32_t> indices) {
        auto v = detail::triples<float>(xyz, "rta_push_triangles", "vertices");
        auto t = detail::triples<uint32_t>(indices, "rta_push_triangles", "indices");
        push_triangles(v.first, v.second, t.first, t.second);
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

    // Gives a dynamic object a new mesh (a topology change), built at the next end_frame:
    // arguments as push_triangles'. Until then update_vertices takes the new vertex count.
    void replace_triangles(ObjectId object, const float* xyz, uint32_t vertex_count,
                           const uint32_t* indices, uint32_t triangle_count) {
        check(rta_replace_triangles(ctx_, object.value, xyz, vertex_count, indices,
                                    triangle_count),
              "rta_replace_triangles");
    }

    // The same with views or ranges, as push_triangles.
    template <class Vertices, class Indices>
    void replace_triangles(ObjectId object, const Vertices& vertices, const Indices& indices) {
        auto v = detail::triples<float>(vertices, "rta_replace_triangles", "vertices");
        auto t = detail::triples<uint32_t>(indices, "rta_replace_triangles", "indices");
        replace_triangles(object, v.first, v.second, t.first, t.second);
    }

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
            detail::drop_pending_error();
            throw;
        }
        return id;
    }

    ObjectId add_mesh(span<const float> xyz, span<const uint32_t> indices, Accel accel = Accel::Auto,
                      Motion motion = Motion::Static) {
        auto v = detail::triples<float>(xyz, "rta_push_triangles", "vertices");
        auto t = detail::triples<uint32_t>(indices, "rta_push_triangles", "indices");
        return add_mesh(v.first, v.second, t.first, t.second, accel, motion);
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

    void update_vertices(ObjectId object, span<const float> xyz) {
        auto v = detail::triples<float>(xyz, "rta_update_vertices", "vertices");
        update_vertices(object, v.first, v.second);
    }

    template <class Vertices>
    void update_vertices(ObjectId object, const Vertices& vertices) {
        auto v = detail::triples<float>(vertices, "rta_update_vertices", "vertices");
        update_vertices(object, v.first, v.second);
    }

    // add_mesh as an owning handle: the object is deleted when the handle goes.
    template <class Vertices, class Indices>
    Object create_object(const Vertices& vertices, const Indices& indices, Accel accel = Accel::Auto,
                         Motion motion = Motion::Static) {
        return Object(ctx_, add_mesh(vertices, indices, accel, motion));
    }
    Object create_object(span<const float> xyz, span<const uint32_t> indices, Accel accel = Accel::Auto,
                         Motion motion = Motion::Static) {
        return Object(ctx_, add_mesh(xyz, indices, accel, motion));
    }

    // Deletes an object and its instances from the next frame on.
    void delete_object(ObjectId object) {
        check(rta_delete_object(ctx_, object.value), "rta_delete_object");
    }

    // --- per-object settings and figures (see rtanim.h for when each applies)

    // The builder; for a built object it applies at the next end_frame (a rebuild).
    void set_build(ObjectId object, Build build) {
        check(rta_object_set_build(ctx_, object.value, static_cast<RtaBuild>(build)), "rta_object_set_build");
    }
    // How a built object follows update_vertices from now on.
    void set_update(ObjectId object, Update update) {
        check(rta_object_set_update(ctx_, object.value, static_cast<RtaUpdate>(update)), "rta_object_set_update");
    }
    // SAH growth factor (>= 1, default 1.5) before Update::RefitOrRebuild rebuilds.
    void set_rebuild_threshold(ObjectId object, float factor) {
        check(rta_object_set_rebuild_threshold(ctx_, object.value, factor), "rta_object_set_rebuild_threshold");
    }
    // Lazy build (the kd-tree builds cells as rays reach them); the BVH refuses true.
    void set_lazy_build(ObjectId object, bool lazy = true) {
        check(rta_object_set_lazy_build(ctx_, object.value, lazy ? 1u : 0u), "rta_object_set_lazy_build");
    }
    // A grid object's density (0: the default of 2 cells per triangle) and traversal options.
    void set_grid_options(ObjectId object, float cells_per_triangle = 0.0f, GridFlags flags = GridFlags::Default) {
        check(rta_object_set_grid_options(ctx_, object.value, cells_per_triangle, static_cast<RtaGridFlags>(flags)),
              "rta_object_set_grid_options");
    }
    // What the last end_frame did: times, what happened to each object, counts, memory.
    RtaFrameStats frame_stats() const {
        RtaFrameStats out{};
        check(rta_frame_stats(ctx_, &out), "rta_frame_stats");
        return out;
    }
    // Settings in force and figures of a built object's structure.
    RtaObjectStats stats(ObjectId object) const {
        RtaObjectStats out{};
        check(rta_object_stats(ctx_, object.value, &out), "rta_object_stats");
        return out;
    }
    BuiltSoFar built_so_far(ObjectId object) const {
        BuiltSoFar out;
        check(rta_object_built_so_far(ctx_, object.value, &out.nodes, &out.triangle_refs), "rta_object_built_so_far");
        return out;
    }
    // Asynchronous rebuilds of the object that failed in the background since it was built.
    uint64_t background_failures(ObjectId object) const {
        uint64_t out = 0;
        check(rta_object_background_failures(ctx_, object.value, &out), "rta_object_background_failures");
        return out;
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
    // Points an instance at another built object from the next frame on, keeping its
    // transform and mask (pose switching among prebuilt poses).
    void set_instance_object(InstanceId instance, ObjectId object) {
        check(rta_set_instance_object(ctx_, instance.value, object.value),
              "rta_set_instance_object");
    }
    // The instance's 32-bit mask from the next frame on (all ones until set): rays traced with
    // a mask skip it when ray_mask & mask == 0; a mask of 0 hides it from every ray.
    void set_instance_mask(InstanceId instance, uint32_t mask) {
        check(rta_set_instance_mask(ctx_, instance.value, mask), "rta_set_instance_mask");
    }

    // --- callbacks

    // Gives an object a hit filter, a callable invocable as FilterFunction (bool(const RtaRay&,
    // const RtaHit&)), from the next end_frame on; frames committed before keep the filter
    // they had. It runs inside the tracing calls, on their threads, concurrently and possibly
    // more than once per candidate: it must be thread-safe, and its answer depend on its
    // arguments only. Each filter set is kept until the Context is destroyed.
    //
    // An exception it throws rejects the candidate, and the tracing member that ran it
    // rethrows it once the C call has returned (its results are then unspecified); later
    // candidates of that call are rejected without calling the filter. A C call made directly
    // through get() cannot rethrow: there the exception only rejects the candidate.
    template <class F, class = std::enable_if_t<!std::is_same_v<std::decay_t<F>, std::nullptr_t>>>
    void set_filter(ObjectId object, F&& filter) {
        auto fn = std::make_unique<FilterFunction>(std::forward<F>(filter));
        if (!*fn) return set_filter(object, nullptr);
        void* user = fn.get();
        keep(callbacks().filters, std::move(fn));  // before the call: a trace may use it at once
        check(rta_object_set_filter(ctx_, object.value, detail::filter_trampoline, user), "rta_object_set_filter");
    }
    // Removes the object's filter from the next end_frame on.
    void set_filter(ObjectId object, std::nullptr_t) {
        check(rta_object_set_filter(ctx_, object.value, nullptr, nullptr), "rta_object_set_filter");
    }

    // Calls `callback` (invocable as ErrorFunction: void(RtaStatus, const std::string&)) with
    // the status and message of every call on the context that fails, on its thread, before
    // the wrapper throws rtanim::Error for it. If the callable throws, the wrapper member
    // throws that exception instead of rtanim::Error (a destructor, which ignores failures,
    // drops it). It may run on several threads at once. Kept until the Context is destroyed.
    template <class F, class = std::enable_if_t<!std::is_same_v<std::decay_t<F>, std::nullptr_t>>>
    void set_error_callback(F&& callback) {
        auto fn = std::make_unique<ErrorFunction>(std::forward<F>(callback));
        if (!*fn) return set_error_callback(nullptr);
        void* user = fn.get();
        keep(callbacks().error_callbacks, std::move(fn));
        check(rta_set_error_callback(ctx_, detail::error_trampoline, user), "rta_set_error_callback");
    }
    // No error callback from now on.
    void set_error_callback(std::nullptr_t) {
        check(rta_set_error_callback(ctx_, nullptr, nullptr), "rta_set_error_callback");
    }

    // instantiate as an owning handle (removed when the handle goes), with the current matrix
    // or with `m` (the current matrix is then left as it was).
    Instance create_instance(ObjectId object) { return Instance(ctx_, instantiate(object)); }
    Instance create_instance(ObjectId object, const Matrix& m) {
        Instance inst(ctx_, instantiate(object));
        set_transform(inst, m);  // on failure `inst` removes the new instance
        return inst;
    }

    // Commits the edits made since the last frame.
    void end_frame() { check(rta_end_frame(ctx_), "rta_end_frame"); }

    // --- tracing (the last committed frame; thread-safe)

    // `mask`: the rays' mask; they skip the instances whose mask shares no bit with it
    // (rta_trace_masked and the other _masked calls; mask_all makes the unmasked call).
    void trace(const RtaRay* rays, RtaHit* hits, std::size_t count, uint32_t flags = 0,
               uint32_t mask = mask_all) const {
        detail::CallScope scope;
        if (mask == mask_all)
            detail::check_traced(ctx_, scope, rta_trace(ctx_, rays, hits, count, flags), "rta_trace");
        else
            detail::check_traced(ctx_, scope, rta_trace_masked(ctx_, rays, hits, count, flags, mask),
                                 "rta_trace_masked");
    }
    // Writes hits[0..rays.size()); throws if `hits` is shorter.
    void trace(span<const RtaRay> rays, span<RtaHit> hits, uint32_t flags = 0, uint32_t mask = mask_all) const {
        detail::check_fits(hits.size(), rays.size(), "rta_trace", "hits");
        trace(rays.data(), hits.data(), rays.size(), flags, mask);
    }
    std::vector<RtaHit> trace(span<const RtaRay> rays, uint32_t flags = 0, uint32_t mask = mask_all) const {
        std::vector<RtaHit> hits(rays.size());
        trace(rays.data(), hits.data(), rays.size(), flags, mask);
        return hits;
    }

    // occluded[i] is 1 if anything lies within ray i's (tnear, tfar), else 0.
    void occluded(const RtaRay* rays, uint8_t* occluded, std::size_t count, uint32_t flags = 0,
                  uint32_t mask = mask_all) const {
        detail::CallScope scope;
        if (mask == mask_all)
            detail::check_traced(ctx_, scope, rta_occluded(ctx_, rays, occluded, count, flags), "rta_occluded");
        else
            detail::check_traced(ctx_, scope, rta_occluded_masked(ctx_, rays, occluded, count, flags, mask),
                                 "rta_occluded_masked");
    }
    void occluded(span<const RtaRay> rays, span<uint8_t> out, uint32_t flags = 0, uint32_t mask = mask_all) const {
        detail::check_fits(out.size(), rays.size(), "rta_occluded", "the occlusion array");
        occluded(rays.data(), out.data(), rays.size(), flags, mask);
    }
    std::vector<uint8_t> occluded(span<const RtaRay> rays, uint32_t flags = 0, uint32_t mask = mask_all) const {
        std::vector<uint8_t> occ(rays.size());
        occluded(rays.data(), occ.data(), rays.size(), flags, mask);
        return occ;
    }

    // Packets: entries 0..packet.count of the results are written.
    void trace_packet(const RtaPacket& packet, RtaPacketHit& out, uint32_t mask = mask_all) const {
        detail::CallScope scope;
        if (mask == mask_all)
            detail::check_traced(ctx_, scope, rta_trace_packet(ctx_, &packet, &out), "rta_trace_packet");
        else
            detail::check_traced(ctx_, scope, rta_trace_packet_masked(ctx_, &packet, &out, mask),
                                 "rta_trace_packet_masked");
    }
    void occluded_packet(const RtaPacket& packet, std::array<uint8_t, RTA_PACKET_MAX>& out,
                         uint32_t mask = mask_all) const {
        detail::CallScope scope;
        if (mask == mask_all)
            detail::check_traced(ctx_, scope, rta_occluded_packet(ctx_, &packet, out.data()), "rta_occluded_packet");
        else
            detail::check_traced(ctx_, scope, rta_occluded_packet_masked(ctx_, &packet, out.data(), mask),
                                 "rta_occluded_packet_masked");
    }

private:
    void check(RtaStatus s, const char* call) const { detail::check(ctx_, s, call); }

    detail::Callbacks& callbacks() {
        if (!callbacks_) callbacks_ = std::make_unique<detail::Callbacks>();  // moved from
        return *callbacks_;
    }
    template <class T>
    void keep(std::vector<std::unique_ptr<T>>& list, std::unique_ptr<T> fn) {
        std::lock_guard<std::mutex> lock(callbacks_->mutex);  // editing calls may race
        list.push_back(std::move(fn));
    }

    // Allocated before the context, so that a failed allocation leaks no context.
    std::unique_ptr<detail::Callbacks> callbacks_;
    RtaContext* ctx_;
};

// Pushes the matrix stack on construction and pops it on destruction (never throws; a pop that
// fails because the scope's entry was already popped is ignored).
class MatrixScope {
public:
    explicit MatrixScope(Context& ctx) : ctx_(ctx.get()) { ctx.push_matrix(); }
    ~MatrixScope() {
        if (rta_pop_matrix(ctx_) != RTA_OK) detail::drop_pending_error();
    }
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

inline void make_packet(span<const RtaRay> rays, RtaPacket& out, uint32_t flags = 0) {
    make_packet(rays.data(), rays.size(), out, flags);
}

// Lane i of a packet result as an RtaHit.
inline RtaHit hit_at(const RtaPacketHit& h, std::size_t i) {
    return RtaHit{h.t[i],    h.u[i],       h.v[i],         h.ng_x[i],        h.ng_y[i],
                  h.ng_z[i], h.prim_id[i], h.object_id[i], h.instance_id[i]};
}

}  // namespace rtanim

#endif  // RTANIM_HPP
