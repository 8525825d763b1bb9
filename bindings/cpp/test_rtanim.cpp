// test_rtanim.cpp: tests of the C++ wrapper (rtanim.hpp) against the installed librtanim.
//
// Hits are checked against an independent double-precision brute force (Moller-Trumbore over
// every world-space triangle) on a procedural torus and on bunny.off, for static, instanced
// (rotated, scaled, mirrored), refitted and rebuilt objects, through single rays, packets and
// occlusion. Also: errors throw rtanim::Error with the library's message, RAII frees (contexts,
// and the Object / Instance handles), MatrixScope restores the stack, the per-object settings
// (builders, updates, lazy builds, grid options) keep results exact, and rtanim::span views
// (std::span under C++20) are accepted wherever arrays are.
//
// bunny.off is read from $RTANIM_SCENES, default <repo>/../shared/scenes (the repository root
// is found from this file's path, or from -DRTANIM_REPO_ROOT="..."); a missing mesh fails.
//
// Build (one line):
//   g++ -std=c++17 -O2 -Wall -Wextra -Werror $(pkg-config --cflags rtanim) test_rtanim.cpp
//       $(pkg-config --libs rtanim) -o test_rtanim
// Prints one line per test and "N passed, M failed"; exits non-zero on any failure.
#include "rtanim.hpp"

#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <functional>
#include <limits>
#include <memory>
#include <mutex>
#include <optional>
#include <random>
#include <sstream>
#include <string>
#include <thread>
#include <unordered_map>
#include <vector>

#include <unistd.h>

using rtanim::Accel;
using rtanim::Context;
using rtanim::InstanceId;
using rtanim::Matrix;
using rtanim::Motion;
using rtanim::ObjectId;

// ----- a tiny harness ------------------------------------------------------------------------

namespace {

int g_failures_in_test = 0;

void fail(const std::string& msg) {
    if (g_failures_in_test < 12) std::fprintf(stderr, "    FAIL: %s\n", msg.c_str());
    if (g_failures_in_test == 12) std::fprintf(stderr, "    (further failures not shown)\n");
    ++g_failures_in_test;
}

#define EXPECT(cond, msg)                                                         \
    do {                                                                          \
        if (!(cond)) {                                                            \
            std::ostringstream expect_os_;                                        \
            expect_os_ << "line " << __LINE__ << ": " << #cond << ": " << msg;    \
            fail(expect_os_.str());                                               \
        }                                                                         \
    } while (0)

// Runs f; it must throw rtanim::Error with status `want` and the library's message, which must
// equal ctx.last_error() right afterwards. Returns the message ("" if it did not throw).
template <class F>
std::string expect_error(const Context& ctx, RtaStatus want, const char* call, const std::string& what, F f) {
    try {
        f();
    } catch (const rtanim::Error& e) {
        const std::string lib = ctx.last_error();
        EXPECT(e.status() == want, what << ": status " << rtanim::status_name(e.status()) << ", want "
                                        << rtanim::status_name(want) << " (" << e.what() << ")");
        EXPECT(!e.message().empty(), what << ": empty message");
        EXPECT(e.message() == lib, what << ": message \"" << e.message() << "\" is not rta_last_error \""
                                        << lib << "\"");
        EXPECT(std::string(e.what()).find(e.message()) != std::string::npos, what << ": what() lacks the message");
        EXPECT(std::strcmp(e.call(), call) == 0, what << ": call() is " << e.call() << ", want " << call);
        const std::runtime_error* base = &e;  // Error is a std::runtime_error
        EXPECT(std::string(base->what()) == e.what(), what);
        return e.message();
    } catch (const std::exception& e) {
        fail(what + ": threw something other than rtanim::Error: " + e.what());
        return "";
    }
    fail(what + ": did not throw");
    return "";
}

// ----- double-precision reference ------------------------------------------------------------

using V3 = std::array<double, 3>;
using M34 = std::array<double, 12>;  // row-major 3x4, like the C API

V3 sub(V3 a, V3 b) { return {a[0] - b[0], a[1] - b[1], a[2] - b[2]}; }
V3 cross(V3 a, V3 b) { return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]}; }
double dot(V3 a, V3 b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
double norm(V3 a) { return std::sqrt(dot(a, a)); }

M34 m_identity() { return {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0}; }

M34 m_mul(const M34& a, const M34& b) {  // a * b, both affine
    M34 r{};
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 4; ++j) {
            double s = 0;
            for (int k = 0; k < 3; ++k) s += a[i * 4 + k] * b[k * 4 + j];
            r[i * 4 + j] = s + (j == 3 ? a[i * 4 + 3] : 0.0);
        }
    }
    return r;
}

M34 m_translate(double x, double y, double z) { return {1, 0, 0, x, 0, 1, 0, y, 0, 0, 1, z}; }
M34 m_scale(double x, double y, double z) { return {x, 0, 0, 0, 0, y, 0, 0, 0, 0, z, 0}; }

// Right-handed rotation by `deg` degrees about `axis` (as glRotate).
M34 m_rotate(double deg, V3 axis) {
    const double len = norm(axis);
    const double x = axis[0] / len, y = axis[1] / len, z = axis[2] / len;
    const double a = deg * 3.14159265358979323846 / 180.0, c = std::cos(a), s = std::sin(a), t = 1 - c;
    return {t * x * x + c,     t * x * y - s * z, t * x * z + s * y, 0,
            t * x * y + s * z, t * y * y + c,     t * y * z - s * x, 0,
            t * x * z - s * y, t * y * z + s * x, t * z * z + c,     0};
}

V3 m_apply(const M34& m, V3 p) {
    return {m[0] * p[0] + m[1] * p[1] + m[2] * p[2] + m[3], m[4] * p[0] + m[5] * p[1] + m[6] * p[2] + m[7],
            m[8] * p[0] + m[9] * p[1] + m[10] * p[2] + m[11]};
}

Matrix to_float(const M34& m) {
    Matrix r{};
    for (int i = 0; i < 12; ++i) r[i] = static_cast<float>(m[i]);
    return r;
}

struct Mesh {
    std::vector<float> xyz;
    std::vector<uint32_t> idx;
    uint32_t vertices() const { return static_cast<uint32_t>(xyz.size() / 3); }
    uint32_t triangles() const { return static_cast<uint32_t>(idx.size() / 3); }
};

struct Tri {
    V3 a, b, c;
    V3 e1, e2;      // b - a, c - a
    double area2;   // |e1 x e2|
    bool degenerate;
    uint32_t prim, object, instance;
};

struct Cand {
    bool hit;        // t in the interval and inside (margin >= 0)
    double t, u, v;  // u, v: weights of b and c
    double margin;   // min barycentric; -1 when clearly outside
};

constexpr double kEdgeEps = 2e-4;  // barycentric margin below which a ray counts as ambiguous

// Moller-Trumbore in double precision; dlen is |d|.
Cand intersect(const Tri& tri, V3 o, V3 d, double dlen, double tnear, double tfar) {
    Cand r{false, 0, 0, 0, -1};
    const V3 p = cross(d, tri.e2);
    const double det = dot(tri.e1, p);
    if (det == 0.0) return r;
    const double inv = 1.0 / det;
    const V3 s = sub(o, tri.a);
    const double u = dot(s, p) * inv;
    if (!(u > -kEdgeEps && u < 1 + kEdgeEps)) return r;
    const V3 q = cross(s, tri.e1);
    const double v = dot(d, q) * inv;
    if (!(v > -kEdgeEps && u + v < 1 + kEdgeEps)) return r;
    r.t = dot(tri.e2, q) * inv;
    r.u = u;
    r.v = v;
    r.margin = std::min({u, v, 1.0 - u - v});
    // Rays nearly in the triangle's plane are numerically ambiguous as well.
    if (std::fabs(det) < 1e-4 * dlen * tri.area2) r.margin = std::min(r.margin, 0.0);
    r.hit = r.margin >= 0 && r.t > tnear && r.t < tfar;
    return r;
}

Cand intersect(const Tri& tri, const RtaRay& r) {
    const V3 d{r.dir_x, r.dir_y, r.dir_z};
    return intersect(tri, {r.org_x, r.org_y, r.org_z}, d, norm(d), r.tnear, r.tfar);
}

struct Ref {
    bool hit = false;
    bool ambiguous = false;
    double t = std::numeric_limits<double>::infinity(), u = 0, v = 0;
    const Tri* tri = nullptr;
};

struct RefScene {
    std::vector<Tri> tris;
    std::unordered_map<uint64_t, size_t> by_id;  // instance << 32 | prim
    V3 lo{1e300, 1e300, 1e300}, hi{-1e300, -1e300, -1e300};

    // `keep`, if given, leaves out the triangles it refuses (the others keep their prim ids).
    void add(const Mesh& m, const M34& xf, ObjectId obj, InstanceId inst,
             const std::function<bool(uint32_t)>& keep = nullptr) {
        for (uint32_t i = 0; i < m.triangles(); ++i) {
            if (keep && !keep(i)) continue;
            Tri t;
            V3* vs[3] = {&t.a, &t.b, &t.c};
            for (int k = 0; k < 3; ++k) {
                const uint32_t j = m.idx[3 * i + k];
                *vs[k] = m_apply(xf, {m.xyz[3 * j], m.xyz[3 * j + 1], m.xyz[3 * j + 2]});
                for (int c = 0; c < 3; ++c) {
                    lo[c] = std::min(lo[c], (*vs[k])[c]);
                    hi[c] = std::max(hi[c], (*vs[k])[c]);
                }
            }
            t.e1 = sub(t.b, t.a);
            t.e2 = sub(t.c, t.a);
            t.area2 = norm(cross(t.e1, t.e2));
            t.degenerate = t.area2 <= 1e-9 * norm(t.e1) * norm(t.e2);
            t.prim = i;
            t.object = obj.value;
            t.instance = inst.value;
            by_id[(uint64_t(inst.value) << 32) | i] = tris.size();
            tris.push_back(t);
        }
    }

    // Closest hits of all rays. Loops over blocks of rays inside the loop over triangles, so
    // that the triangles stream through the cache once per block, not once per ray.
    std::vector<Ref> trace(const std::vector<RtaRay>& rays) const {
        constexpr size_t kBlock = 64;
        const double inf = std::numeric_limits<double>::infinity();
        std::vector<Ref> out(rays.size());
        for (size_t s = 0; s < rays.size(); s += kBlock) {
            const size_t n = std::min(kBlock, rays.size() - s);
            V3 o[kBlock], d[kBlock];
            double dlen[kBlock], second[kBlock], nearest_edge[kBlock];  // nearest ambiguous candidate
            for (size_t k = 0; k < n; ++k) {
                const RtaRay& r = rays[s + k];
                o[k] = {r.org_x, r.org_y, r.org_z};
                d[k] = {r.dir_x, r.dir_y, r.dir_z};
                dlen[k] = norm(d[k]);
                second[k] = nearest_edge[k] = inf;
            }
            for (const Tri& tri : tris) {
                for (size_t k = 0; k < n; ++k) {
                    const RtaRay& r = rays[s + k];
                    const Cand c = intersect(tri, o[k], d[k], dlen[k], r.tnear, r.tfar);
                    if (c.margin <= -kEdgeEps) continue;  // clearly outside
                    const bool in_range = c.t > r.tnear * (1 - 1e-6) - 1e-9 && c.t < r.tfar * (1 + 1e-6) + 1e-9;
                    const bool near_edge = c.margin < kEdgeEps || tri.degenerate;
                    const bool near_ends = std::fabs(c.t - r.tnear) < 1e-5 * (1 + std::fabs(c.t)) ||
                                           std::fabs(c.t - r.tfar) < 1e-5 * (1 + std::fabs(c.t));
                    if (in_range && (near_edge || near_ends)) nearest_edge[k] = std::min(nearest_edge[k], c.t);
                    if (!c.hit || tri.degenerate) continue;
                    Ref& best = out[s + k];
                    if (c.t < best.t) {
                        second[k] = best.t;
                        best.hit = true;
                        best.t = c.t;
                        best.u = c.u;
                        best.v = c.v;
                        best.tri = &tri;
                    } else {
                        second[k] = std::min(second[k], c.t);
                    }
                }
            }
            for (size_t k = 0; k < n; ++k) {
                Ref& best = out[s + k];
                if (std::isfinite(nearest_edge[k]) && nearest_edge[k] <= best.t * (1 + 1e-5)) best.ambiguous = true;
                if (best.hit && second[k] - best.t <= 1e-5 * (1 + best.t)) best.ambiguous = true;
            }
        }
        return out;
    }

    const Tri* find(uint32_t instance, uint32_t prim) const {
        auto it = by_id.find((uint64_t(instance) << 32) | prim);
        return it == by_id.end() ? nullptr : &tris[it->second];
    }
};

bool is_miss(const RtaHit& h) {
    return std::isinf(h.t) && h.t > 0 && h.prim_id == RTA_INVALID_ID && h.object_id == RTA_INVALID_ID &&
           h.instance_id == RTA_INVALID_ID;
}

std::string str(const RtaRay& r) {
    std::ostringstream s;
    s.precision(9);
    s << "ray o=(" << r.org_x << "," << r.org_y << "," << r.org_z << ") d=(" << r.dir_x << "," << r.dir_y << ","
      << r.dir_z << ") [" << r.tnear << "," << r.tfar << "]";
    return s.str();
}

struct Stats {
    size_t hits = 0, misses = 0, ambiguous = 0;
};

// Compares the library's hits with the brute force.
Stats compare(const std::string& label, const RefScene& scene, const std::vector<RtaRay>& rays,
              const std::vector<Ref>& refs, const std::vector<RtaHit>& hits) {
    Stats st;
    for (size_t i = 0; i < rays.size(); ++i) {
        const RtaRay& r = rays[i];
        const RtaHit& h = hits[i];
        const Ref& ref = refs[i];
        const double ttol = 1e-4 * (1 + ref.t);
        if (ref.ambiguous) {
            ++st.ambiguous;
            if (is_miss(h)) {
                EXPECT(!ref.hit, label << ": " << str(r) << " missed; reference t=" << ref.t);
            } else {
                const Tri* tri = scene.find(h.instance_id, h.prim_id);
                EXPECT(tri != nullptr, label << ": hit of unknown instance/prim " << h.instance_id << "/" << h.prim_id);
                if (tri) {
                    const Cand c = intersect(*tri, r);
                    EXPECT(c.margin > -10 * kEdgeEps && std::fabs(c.t - h.t) <= ttol,
                           label << ": " << str(r) << " hit prim " << h.prim_id << " at t=" << h.t
                                 << " where it is not (t=" << c.t << ", margin " << c.margin << ")");
                }
                EXPECT(!ref.hit || h.t <= ref.t + ttol, label << ": " << str(r) << " t=" << h.t << " beyond " << ref.t);
            }
            continue;
        }
        if (!ref.hit) {
            ++st.misses;
            EXPECT(is_miss(h), label << ": " << str(r) << " should miss, hit prim " << h.prim_id << " t=" << h.t);
            continue;
        }
        ++st.hits;
        const Tri& tri = *ref.tri;
        const bool ids = h.prim_id == tri.prim && h.object_id == tri.object && h.instance_id == tri.instance;
        EXPECT(ids, label << ": " << str(r) << " hit " << h.instance_id << "/" << h.object_id << "/" << h.prim_id
                          << ", want " << tri.instance << "/" << tri.object << "/" << tri.prim);
        if (!ids) continue;
        EXPECT(std::fabs(h.t - ref.t) <= ttol, label << ": " << str(r) << " t=" << h.t << ", want " << ref.t);
        EXPECT(std::fabs(h.u - ref.u) <= 1e-3 && std::fabs(h.v - ref.v) <= 1e-3,
               label << ": " << str(r) << " u,v=" << h.u << "," << h.v << ", want " << ref.u << "," << ref.v);
        V3 n = cross(sub(tri.b, tri.a), sub(tri.c, tri.a));
        const double len = norm(n);
        n = {n[0] / len, n[1] / len, n[2] / len};
        const double ndot = n[0] * h.ng_x + n[1] * h.ng_y + n[2] * h.ng_z;
        EXPECT(ndot > 0.9999, label << ": " << str(r) << " normal (" << h.ng_x << "," << h.ng_y << "," << h.ng_z
                                    << ") vs (" << n[0] << "," << n[1] << "," << n[2] << ")");
    }
    return st;
}

// Occlusion of rays cut before (x0.5) or after (x1.5) their unambiguous closest hit: nothing
// lies nearer than that hit (else the ray would not be unambiguous), so the answers are known.
void check_occlusion(const std::string& label, const Context& ctx, const std::vector<RtaRay>& rays,
                     const std::vector<Ref>& refs, uint32_t mask = rtanim::mask_all) {
    std::vector<RtaRay> cut;
    std::vector<uint8_t> want;
    for (size_t i = 0; i < rays.size(); ++i) {
        if (refs[i].ambiguous) continue;
        RtaRay r = rays[i];
        const bool before = i % 2 == 1;
        if (refs[i].hit) r.tfar = static_cast<float>(refs[i].t * (before ? 0.5 : 1.5));
        cut.push_back(r);
        want.push_back(refs[i].hit && !before ? 1 : 0);
    }
    const std::vector<uint8_t> occ = ctx.occluded(cut, 0, mask);
    size_t ones = 0;
    for (size_t i = 0; i < cut.size(); ++i) {
        EXPECT(occ[i] == want[i], label << ": occluded " << int(occ[i]) << ", want " << int(want[i]) << " for "
                                        << str(cut[i]));
        ones += want[i];
    }
    EXPECT(ones > 0 && ones < cut.size(), label << ": occlusion cases must include both answers");
    // Packets of occlusion rays give the same answers.
    RtaPacket packet;
    std::array<uint8_t, RTA_PACKET_MAX> pocc{};
    for (size_t s = 0; s < cut.size(); s += RTA_PACKET_MAX) {
        const size_t n = std::min<size_t>(RTA_PACKET_MAX, cut.size() - s);
        rtanim::make_packet(&cut[s], n, packet);
        ctx.occluded_packet(packet, pocc, mask);
        for (size_t i = 0; i < n; ++i)
            EXPECT(pocc[i] == occ[s + i], label << ": packet occlusion differs for " << str(cut[s + i]));
    }
}

// Traces `rays` singly and in packets of `size`; packets must give bitwise the same t and the
// same ids (which may differ only on an exact tie in t).
void check_packets(const std::string& label, const Context& ctx, const std::vector<RtaRay>& rays,
                   const std::vector<RtaHit>& single, size_t size, uint32_t packet_flags = 0,
                   uint32_t mask = rtanim::mask_all) {
    RtaPacket packet;
    RtaPacketHit out;
    for (size_t s = 0; s < rays.size(); s += size) {
        const size_t n = std::min(size, rays.size() - s);
        rtanim::make_packet(&rays[s], n, packet, packet_flags);
        ctx.trace_packet(packet, out, mask);
        for (size_t i = 0; i < n; ++i) {
            const RtaHit p = rtanim::hit_at(out, i), &h = single[s + i];
            uint32_t pt, ht;
            std::memcpy(&pt, &p.t, 4);
            std::memcpy(&ht, &h.t, 4);
            const bool ids = p.instance_id == h.instance_id && p.object_id == h.object_id && p.prim_id == h.prim_id;
            EXPECT(pt == ht && (ids || std::isfinite(p.t)),
                   label << " x" << size << ": ray " << s + i << " packet t=" << p.t << " prim " << p.prim_id
                         << ", single t=" << h.t << " prim " << h.prim_id);
        }
    }
}

// Rays from a sphere around the box toward random points in it, with unnormalised directions.
// Under valgrind (scripts/memcheck.sh sets RTANIM_TEST_QUICK) a quarter of the rays: every
// call and path is still taken, and the brute force costs a quarter.
size_t ray_count(size_t n) {
    static const bool quick = std::getenv("RTANIM_TEST_QUICK") != nullptr;
    return quick ? std::max<size_t>(n / 4, 64) : n;
}

std::vector<RtaRay> make_rays(V3 lo, V3 hi, size_t n, uint32_t seed) {
    n = ray_count(n);
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> u01(0.0, 1.0);
    const V3 c{(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, (lo[2] + hi[2]) / 2};
    const double radius = norm(sub(hi, lo));
    std::vector<RtaRay> rays;
    rays.reserve(n);
    while (rays.size() < n) {
        V3 dir{u01(rng) * 2 - 1, u01(rng) * 2 - 1, u01(rng) * 2 - 1};
        const double l = norm(dir);
        if (l < 0.1 || l > 1) continue;
        const V3 o{c[0] + dir[0] / l * radius, c[1] + dir[1] / l * radius, c[2] + dir[2] / l * radius};
        V3 target;
        for (int k = 0; k < 3; ++k) {
            const double ext = hi[k] - lo[k];
            target[k] = lo[k] - 0.1 * ext + 1.2 * ext * u01(rng);
        }
        const double scale = 0.5 + 1.5 * u01(rng);
        RtaRay r;
        r.org_x = float(o[0]);
        r.org_y = float(o[1]);
        r.org_z = float(o[2]);
        r.dir_x = float((target[0] - o[0]) * scale);
        r.dir_y = float((target[1] - o[1]) * scale);
        r.dir_z = float((target[2] - o[2]) * scale);
        r.tnear = rays.size() % 7 == 3 ? float(0.2 / scale) : 0.0f;  // some start part-way along
        r.tfar = std::numeric_limits<float>::infinity();
        rays.push_back(r);
    }
    return rays;
}

// Traces single, in packets of 256 and 37 (one with the common-origin flag on rays that share
// an origin), and checks everything against the reference; `mask`: the rays' mask.
void check_all(const std::string& label, const Context& ctx, const RefScene& scene, const std::vector<RtaRay>& rays,
               uint32_t mask = rtanim::mask_all) {
    const std::vector<RtaHit> hits = ctx.trace(rays, 0, mask);
    const std::vector<Ref> refs = scene.trace(rays);
    const Stats st = compare(label, scene, rays, refs, hits);
    if (std::getenv("RTANIM_TEST_VERBOSE"))
        std::printf("    %s: %zu rays, %zu hits, %zu misses, %zu ambiguous\n", label.c_str(), rays.size(), st.hits,
                    st.misses, st.ambiguous);
    EXPECT(st.hits * 5 >= rays.size() && st.misses > 0,
           label << ": " << st.hits << " hits, " << st.misses << " misses of " << rays.size() << " rays");
    EXPECT(st.ambiguous * 20 <= rays.size(), label << ": " << st.ambiguous << " ambiguous rays of " << rays.size());
    // In-place overload gives the same as the vector one.
    std::vector<RtaHit> again(rays.size());
    ctx.trace(rays.data(), again.data(), rays.size(), RTA_TRACE_COHERENT, mask);
    EXPECT(std::memcmp(again.data(), hits.data(), hits.size() * sizeof(RtaHit)) == 0,
           label << ": in-place trace differs");
    check_packets(label, ctx, rays, hits, RTA_PACKET_MAX, 0, mask);
    check_packets(label, ctx, rays, hits, 37, 0, mask);
    check_occlusion(label, ctx, rays, refs, mask);
}

// ----- meshes --------------------------------------------------------------------------------

// A bumpy torus around the z axis: closed, 2 * nu * nv triangles.
Mesh torus(uint32_t nu, uint32_t nv, double R, double r, double phase = 0.0) {
    Mesh m;
    const double pi = 3.14159265358979323846;
    for (uint32_t i = 0; i < nu; ++i) {
        for (uint32_t j = 0; j < nv; ++j) {
            const double a = 2 * pi * i / nu, b = 2 * pi * j / nv;
            const double rr = r * (1 + 0.15 * std::sin(5 * a + 3 * b + phase));
            m.xyz.push_back(float((R + rr * std::cos(b)) * std::cos(a)));
            m.xyz.push_back(float((R + rr * std::cos(b)) * std::sin(a)));
            m.xyz.push_back(float(rr * std::sin(b)));
        }
    }
    for (uint32_t i = 0; i < nu; ++i) {
        for (uint32_t j = 0; j < nv; ++j) {
            const uint32_t a = i * nv + j, b = ((i + 1) % nu) * nv + j, c = ((i + 1) % nu) * nv + (j + 1) % nv,
                           d = i * nv + (j + 1) % nv;
            m.idx.insert(m.idx.end(), {a, b, c, a, c, d});
        }
    }
    return m;
}

// An n x n height field over [-1, 1]^2 in z; `time` moves the wave.
Mesh grid(uint32_t n, double time) {
    Mesh m;
    for (uint32_t i = 0; i <= n; ++i) {
        for (uint32_t j = 0; j <= n; ++j) {
            const double x = -1 + 2.0 * j / n, y = -1 + 2.0 * i / n;
            m.xyz.push_back(float(x));
            m.xyz.push_back(float(y));
            m.xyz.push_back(float(0.3 * std::sin(3 * x + time) * std::cos(2 * y - time)));
        }
    }
    for (uint32_t i = 0; i < n; ++i) {
        for (uint32_t j = 0; j < n; ++j) {
            const uint32_t a = i * (n + 1) + j, b = a + 1, c = a + n + 2, d = a + n + 1;
            m.idx.insert(m.idx.end(), {a, b, c, a, c, d});
        }
    }
    return m;
}

std::string scenes_dir() {
    if (const char* env = std::getenv("RTANIM_SCENES")) return env;
#ifdef RTANIM_REPO_ROOT
    return std::string(RTANIM_REPO_ROOT) + "/../shared/scenes";
#else
    std::string self = __FILE__;  // <repo>/bindings/cpp/test_rtanim.cpp
    const size_t slash = self.find_last_of('/');
    const std::string dir = slash == std::string::npos ? "." : self.substr(0, slash);
    return dir + "/../../../shared/scenes";
#endif
}

// Reads an OFF file (triangles only). Throws std::runtime_error if it cannot.
Mesh read_off(const std::string& path) {
    std::ifstream in(path);
    if (!in) throw std::runtime_error("cannot open " + path + " (set RTANIM_SCENES to the scenes directory)");
    std::string magic;
    size_t nv = 0, nf = 0, ne = 0;
    in >> magic >> nv >> nf >> ne;
    if (magic != "OFF" || !in) throw std::runtime_error(path + ": not an OFF file");
    Mesh m;
    m.xyz.resize(3 * nv);
    for (float& f : m.xyz) in >> f;
    for (size_t i = 0; i < nf; ++i) {
        uint32_t k, a, b, c;
        in >> k >> a >> b >> c;
        if (k != 3) throw std::runtime_error(path + ": only triangles are supported");
        m.idx.insert(m.idx.end(), {a, b, c});
    }
    if (!in) throw std::runtime_error(path + ": truncated");
    return m;
}

// ----- the tests -----------------------------------------------------------------------------

void test_version() {
    std::ostringstream want;
    want << RTA_VERSION_MAJOR << "." << RTA_VERSION_MINOR << "." << RTA_VERSION_PATCH;
    EXPECT(rtanim::version() == want.str(), "library " << rtanim::version() << ", header " << want.str());
}

void test_empty_scene_misses() {
    Context ctx(1);
    const std::vector<RtaRay> rays = make_rays({-1, -1, -1}, {1, 1, 1}, 10, 1);
    for (const RtaHit& h : ctx.trace(rays)) EXPECT(is_miss(h), "nothing committed yet");
    const Mesh m = torus(8, 6, 1, 0.3);
    const ObjectId o = ctx.add_mesh(m.xyz, m.idx);
    ctx.instantiate(o);
    for (const RtaHit& h : ctx.trace(rays)) EXPECT(is_miss(h), "edits invisible before end_frame");
    EXPECT(ctx.trace(std::vector<RtaRay>{}).empty(), "empty input");
}

void test_static_procedural() {
    for (Accel accel : {Accel::Auto, Accel::Bvh}) {
        Context ctx(2);
        const Mesh m = torus(64, 32, 1.0, 0.35);
        const ObjectId o = ctx.add_mesh(m.xyz.data(), m.vertices(), m.idx.data(), m.triangles(), accel);
        ctx.load_identity();
        const InstanceId inst = ctx.instantiate(o);
        ctx.end_frame();
        RefScene scene;
        scene.add(m, m_identity(), o, inst);
        check_all(accel == Accel::Auto ? "torus/auto" : "torus/bvh", ctx, scene,
                  make_rays(scene.lo, scene.hi, 3000, 7));
    }
}

void test_bunny() {
    const std::string path = scenes_dir() + "/bunny.off";
    const Mesh m = read_off(path);
    EXPECT(m.triangles() == 75408, path << ": " << m.triangles() << " triangles");
    Context ctx;
    // Push the mesh in two calls with triples (std::array) to exercise that overload and the
    // numbering of primitives across pushes.
    std::vector<std::array<float, 3>> verts(m.vertices());
    std::memcpy(verts.data(), m.xyz.data(), m.xyz.size() * sizeof(float));
    std::vector<std::array<uint32_t, 3>> tris(m.triangles());
    std::memcpy(tris.data(), m.idx.data(), m.idx.size() * sizeof(uint32_t));
    const size_t half = tris.size() / 2;
    const ObjectId o = ctx.begin_object(Accel::Bvh, Motion::Static);
    ctx.push_triangles(verts, std::vector<std::array<uint32_t, 3>>(tris.begin(), tris.begin() + half));
    ctx.push_triangles(verts, std::vector<std::array<uint32_t, 3>>(tris.begin() + half, tris.end()));
    ctx.end_object();
    const InstanceId inst = ctx.instantiate(o);
    ctx.end_frame();
    // The reference sees the same triangles in the same order.
    RefScene scene;
    scene.add(m, m_identity(), o, inst);
    check_all("bunny", ctx, scene, make_rays(scene.lo, scene.hi, 1000, 11));
}

void test_instancing() {
    Context ctx(2);
    const Mesh m = torus(40, 20, 1.0, 0.3);
    const ObjectId o = ctx.add_mesh(m.xyz, m.idx, Accel::Bvh);
    RefScene scene;
    M34 cur = m_identity();
    ctx.load_identity();
    ctx.translate(0, 0, 1);
    cur = m_mul(cur, m_translate(0, 0, 1));
    InstanceId a, b, c, d;
    {
        rtanim::MatrixScope scope(ctx);
        ctx.translate(-3, 0, 0);
        ctx.rotate(37, 1, 2, 3);
        a = ctx.instantiate(o);
        scene.add(m, m_mul(m_mul(cur, m_translate(-3, 0, 0)), m_rotate(37, {1, 2, 3})), o, a);
    }
    {
        rtanim::MatrixScope scope(ctx);
        ctx.translate(3, 0, 0);
        ctx.rotate(-80, 0, 1, 0);
        ctx.scale(0.5f, 2.0f, 1.25f);
        b = ctx.instantiate(o);
        scene.add(m, m_mul(m_mul(m_mul(cur, m_translate(3, 0, 0)), m_rotate(-80, {0, 1, 0})), m_scale(0.5, 2, 1.25)),
                  o, b);
    }
    {
        // Mirrored: the normal must follow the world-space winding.
        rtanim::MatrixScope scope(ctx);
        ctx.mult_matrix(to_float(m_translate(0, 3.5, 0)));
        ctx.scale(-1.5f, 1, 1);
        c = ctx.instantiate(o);
        scene.add(m, m_mul(m_mul(cur, m_translate(0, 3.5, 0)), m_scale(-1.5, 1, 1)), o, c);
    }
    // Back at the outer matrix (translate z by 1): the scopes popped.
    d = ctx.instantiate(o);
    scene.add(m, cur, o, d);
    EXPECT(a != b && b != c && c != d && a.valid() && d.valid(), "distinct instance ids");
    ctx.end_frame();
    check_all("instances", ctx, scene, make_rays(scene.lo, scene.hi, 3000, 13));

    // Move one, remove another, via set_transform / load_matrix / remove_instance.
    const M34 moved = m_mul(m_translate(0, -3.5, -1), m_rotate(120, {0, 0, 1}));
    ctx.set_transform(d, to_float(moved));
    ctx.remove_instance(a);
    ctx.load_matrix(to_float(m_scale(0.8, 0.8, 0.8)));
    const InstanceId e = ctx.instantiate(o);
    ctx.end_frame();
    RefScene scene2;
    scene2.add(m, m_mul(m_mul(m_mul(m_identity(), m_translate(0, 0, 1)), m_translate(3, 0, 0)),
                        m_mul(m_rotate(-80, {0, 1, 0}), m_scale(0.5, 2, 1.25))),
               o, b);
    scene2.add(m, m_mul(m_mul(m_translate(0, 0, 1), m_translate(0, 3.5, 0)), m_scale(-1.5, 1, 1)), o, c);
    scene2.add(m, moved, o, d);
    scene2.add(m, m_scale(0.8, 0.8, 0.8), o, e);
    check_all("instances after edits", ctx, scene2, make_rays(scene2.lo, scene2.hi, 2000, 17));

    // Deleting the object removes all its instances.
    ctx.delete_object(o);
    ctx.end_frame();
    for (const RtaHit& h : ctx.trace(make_rays(scene2.lo, scene2.hi, 200, 19))) EXPECT(is_miss(h), "object deleted");
}

void test_deformation() {
    for (Motion motion : {Motion::Deformable, Motion::Dynamic}) {
        const std::string label = motion == Motion::Deformable ? "deformable" : "dynamic";
        Context ctx(2);
        const Mesh m0 = grid(40, 0.0);
        const ObjectId o = ctx.add_mesh(m0.xyz, m0.idx, Accel::Auto, motion);
        ctx.load_identity();
        ctx.rotate(30, 1, 0, 0);
        const M34 xf = m_rotate(30, {1, 0, 0});
        const InstanceId inst = ctx.instantiate(o);
        ctx.end_frame();
        RefScene s0;
        s0.add(m0, xf, o, inst);
        const std::vector<RtaRay> rays = make_rays({-1.2, -1.2, -1.2}, {1.2, 1.2, 1.2}, 1500, 23);
        check_all(label + " frame 0", ctx, s0, rays);
        for (int frame = 1; frame <= 3; ++frame) {
            const Mesh m = grid(40, 0.9 * frame);
            ctx.update_vertices(o, m.xyz);
            // Not visible until end_frame.
            const std::vector<RtaHit> before = ctx.trace(rays);
            compare(label + " pending frame " + std::to_string(frame), s0, rays, s0.trace(rays), before);
            ctx.end_frame();
            RefScene s;
            s.add(m, xf, o, inst);
            check_all(label + " frame " + std::to_string(frame), ctx, s, rays);
            s0 = std::move(s);
        }
    }
}

void test_errors() {
    Context ctx(1);
    const Mesh m = torus(12, 8, 1, 0.3);
    const float xyz[9] = {0, 0, 0, 1, 0, 0, 0, 1, 0};
    const uint32_t tri[3] = {0, 1, 2};
    const ObjectId o = ctx.add_mesh(m.xyz, m.idx);
    const InstanceId inst = ctx.instantiate(o);
    ctx.end_frame();
    const std::vector<RtaRay> rays = make_rays({-1.3, -1.3, -0.4}, {1.3, 1.3, 0.4}, 200, 29);
    const std::vector<RtaHit> before = ctx.trace(rays);

    expect_error(ctx, RTA_ERROR_INVALID_OPERATION, "rta_push_triangles", "push outside an object",
                 [&] { ctx.push_triangles(xyz, 3, tri, 1); });
    expect_error(ctx, RTA_ERROR_INVALID_OPERATION, "rta_pop_matrix", "pop on an empty stack",
                 [&] { ctx.pop_matrix(); });
    expect_error(ctx, RTA_ERROR_INVALID_OPERATION, "rta_end_object", "end without begin", [&] { ctx.end_object(); });
    expect_error(ctx, RTA_ERROR_UNKNOWN_ID, "rta_delete_object", "delete an unknown object",
                 [&] { ctx.delete_object(ObjectId{12345}); });
    expect_error(ctx, RTA_ERROR_UNKNOWN_ID, "rta_instantiate", "instantiate an unknown object",
                 [&] { ctx.instantiate(ObjectId{}); });
    expect_error(ctx, RTA_ERROR_UNKNOWN_ID, "rta_remove_instance", "remove an unknown instance",
                 [&] { ctx.remove_instance(InstanceId{999}); });
    expect_error(ctx, RTA_ERROR_INVALID_OPERATION, "rta_update_vertices", "update a static object",
                 [&] { ctx.update_vertices(o, m.xyz); });
    expect_error(ctx, RTA_ERROR_INVALID_ARGUMENT, "rta_trace", "unknown trace flag",
                 [&] { ctx.trace(rays, 0x80000000u); });
    Matrix bad = rtanim::identity_matrix();
    bad[5] = std::numeric_limits<float>::quiet_NaN();
    expect_error(ctx, RTA_ERROR_INVALID_ARGUMENT, "rta_load_matrix", "NaN matrix", [&] { ctx.load_matrix(bad); });
    expect_error(ctx, RTA_ERROR_INVALID_ARGUMENT, "rta_set_transform", "singular matrix",
                 [&] { ctx.set_transform(inst, Matrix{}); });
    expect_error(ctx, RTA_ERROR_INVALID_ARGUMENT, "rta_begin_object", "out-of-range accel",
                 [&] { ctx.begin_object(static_cast<Accel>(77)); });
    {
        RtaPacket p;
        p.count = 0;
        p.flags = 0;
        RtaPacketHit out;
        expect_error(ctx, RTA_ERROR_INVALID_ARGUMENT, "rta_trace_packet", "empty packet",
                     [&] { ctx.trace_packet(p, out); });
    }
    // A bad index inside add_mesh: the error propagates and no object is left open.
    const uint32_t bad_idx[3] = {0, 1, 7};
    const std::string msg = expect_error(ctx, RTA_ERROR_INVALID_ARGUMENT, "rta_push_triangles",
                                         "index out of range", [&] { ctx.add_mesh(xyz, 3, bad_idx, 1); });
    EXPECT(msg.find('7') != std::string::npos, "message names the bad index: " << msg);
    ctx.begin_object();  // would throw if add_mesh had left its object open
    // Nested begin: the message comes from the library.
    expect_error(ctx, RTA_ERROR_INVALID_OPERATION, "rta_begin_object", "nested begin",
                 [&] { ctx.begin_object(); });
    ctx.end_object();
    // The wrapper's own check: a flat float array whose size is not a multiple of 3.
    try {
        ctx.add_mesh(std::vector<float>{0, 0, 0, 1}, std::vector<uint32_t>{0, 0, 0});
        fail("flat vertex array of 4 floats accepted");
    } catch (const rtanim::Error& e) {
        EXPECT(e.status() == RTA_ERROR_INVALID_ARGUMENT, e.what());
    }
    // Failed calls changed nothing.
    ctx.end_frame();
    const std::vector<RtaHit> after = ctx.trace(rays);
    EXPECT(std::memcmp(before.data(), after.data(), before.size() * sizeof(RtaHit)) == 0,
           "failed calls changed the scene");
    size_t hits = 0;
    for (const RtaHit& h : after) hits += rtanim::is_hit(h) && rtanim::instance_of(h) == inst && rtanim::object_of(h) == o;
    EXPECT(hits > 0, "the scene has hits");
    // Context creation failure.
    try {
        Context huge(1000000);
        fail("rta_context_new(1000000) succeeded");
    } catch (const rtanim::Error& e) {
        EXPECT(!e.message().empty() && e.message() == rta_last_error(nullptr), e.what());
        EXPECT(std::strcmp(e.call(), "rta_context_new") == 0, e.call());
    }
}

long threads_now() {
    std::ifstream in("/proc/self/status");
    std::string key;
    while (in >> key) {
        if (key == "Threads:") {
            long n = -1;
            in >> n;
            return n;
        }
        in.ignore(1 << 20, '\n');
    }
    return -1;
}

long rss_kib() {
    std::ifstream in("/proc/self/statm");
    long size = 0, resident = 0;
    in >> size >> resident;
    return resident * (sysconf(_SC_PAGESIZE) / 1024);
}

// Waits up to 10 s for the thread count to drop to `n` (pool threads exit asynchronously).
bool threads_drop_to(long n) {
    for (int i = 0; i < 200; ++i) {
        if (threads_now() <= n) return true;
        std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    return false;
}

// The thread count once it has stopped changing for 250 ms (threads of freed contexts exit
// asynchronously), or -1.
long settled_threads() {
    long last = threads_now();
    for (int i = 0, same = 0; i < 400 && same < 5; ++i) {
        std::this_thread::sleep_for(std::chrono::milliseconds(50));
        const long now = threads_now();
        same = now == last ? same + 1 : 0;
        last = now;
    }
    return last;
}

void test_raii() {
    const Mesh m = torus(16, 8, 1, 0.3);
    const std::vector<RtaRay> rays = make_rays({-1.3, -1.3, -0.4}, {1.3, 1.3, 0.4}, 100, 31);

    // The destructor frees the context: its build threads go away. (The library also starts
    // rayon's process-wide pool when the first context is created, and those threads live as
    // long as the process; a first context created and freed here keeps them out of the count.)
    { Context warm_up(1); }
    const long base = settled_threads();
    EXPECT(base > 0, "cannot read /proc/self/status");
    {
        Context t(4);
        const ObjectId to = t.add_mesh(m.xyz, m.idx);
        t.instantiate(to);
        t.end_frame();
        EXPECT(threads_now() >= base + 4, "a 4-thread context runs " << threads_now() - base << " more threads");
    }
    EXPECT(threads_drop_to(base), "threads left after the context's destructor: " << threads_now() - base);

    // Move construction and assignment transfer ownership; the moved-from context is empty and
    // its calls fail with the library's NULL-context message.
    Context a(1);
    const ObjectId o = a.add_mesh(m.xyz, m.idx);
    Context b(std::move(a));
    EXPECT(!a && a.get() == nullptr && b, "moved-from context is empty");
    b.instantiate(o);
    b.end_frame();
    Context c(1);
    c = std::move(b);  // frees c's own context
    EXPECT(!b && c, "move assignment");
    EXPECT(threads_drop_to(base + 1), "move assignment did not free the replaced context");
    size_t hits = 0;
    for (const RtaHit& h : c.trace(rays)) hits += rtanim::is_hit(h);
    EXPECT(hits > 0, "moved context still holds its scene");
    try {
        a.end_frame();
        fail("call on a moved-from context did not throw");
    } catch (const rtanim::Error& e) {
        EXPECT(e.status() == RTA_ERROR_INVALID_ARGUMENT, e.what());
        EXPECT(e.message() == rta_last_error(nullptr) && !e.message().empty(), e.what());
    }

    // ... and its memory: building and dropping the same big scene many times must not grow.
    const Mesh big = torus(250, 200, 1, 0.3);  // 100k triangles
    auto round = [&] {
        Context t(1);
        const ObjectId to = t.add_mesh(big.xyz, big.idx);
        t.instantiate(to);
        t.end_frame();
        return rss_kib();
    };
    const long r0 = rss_kib();
    const long held = round() - r0;  // what one live context holds
    for (int i = 0; i < 3; ++i) round();
    const long r1 = rss_kib();
    for (int i = 0; i < 10; ++i) round();
    const long r2 = rss_kib();
    EXPECT(held > 1000, "a 100k-triangle context holds only " << held << " KiB?");
    EXPECT(r2 - r1 < 3 * held, "10 create/free rounds grew RSS by " << r2 - r1 << " KiB (one context: " << held
                                                                     << " KiB)");
    EXPECT(threads_drop_to(base + 1), "threads left after the rounds");

    // MatrixScope pops even when the scope is left by an exception.
    Context s(1);
    const ObjectId so = s.add_mesh(m.xyz, m.idx);
    s.load_identity();
    try {
        rtanim::MatrixScope scope(s);
        s.translate(100, 0, 0);
        throw std::runtime_error("leave the scope");
    } catch (const std::runtime_error&) {
    }
    const InstanceId si = s.instantiate(so);  // with the identity again
    s.end_frame();
    size_t shits = 0;
    for (const RtaHit& h : s.trace(rays)) shits += rtanim::instance_of(h) == si;
    EXPECT(shits == hits, "after the scope the matrix is the identity again (" << shits << " vs " << hits << " hits)");
    expect_error(s, RTA_ERROR_INVALID_OPERATION, "rta_pop_matrix", "stack empty after the scope",
                 [&] { s.pop_matrix(); });
}

void test_packets() {
    Context ctx(2);
    const Mesh m = torus(48, 24, 1.0, 0.35);
    const ObjectId o = ctx.add_mesh(m.xyz, m.idx);
    ctx.instantiate(o);
    ctx.scale(1, 1, -1);
    ctx.translate(0.5f, 0, 0.8f);
    ctx.instantiate(o);
    ctx.end_frame();
    // Incoherent rays in packets of several sizes.
    const std::vector<RtaRay> rays = make_rays({-1.5, -1.5, -1.5}, {2, 1.5, 1.5}, 1024, 37);
    const std::vector<RtaHit> single = ctx.trace(rays);
    for (size_t size : {size_t(1), size_t(7), size_t(64), size_t(RTA_PACKET_MAX)})
        check_packets("packets", ctx, rays, single, size);
    // Coherent rays sharing an origin, with RTA_PACKET_COMMON_ORIGIN.
    std::vector<RtaRay> cam;
    for (int y = 0; y < 16; ++y) {
        for (int x = 0; x < 16; ++x) {
            RtaRay r;
            r.org_x = 0.2f;
            r.org_y = -0.1f;
            r.org_z = 5;
            r.dir_x = (x - 7.5f) / 16;
            r.dir_y = (y - 7.5f) / 16;
            r.dir_z = -1;
            r.tnear = 0;
            r.tfar = std::numeric_limits<float>::infinity();
            cam.push_back(r);
        }
    }
    const std::vector<RtaHit> cs = ctx.trace(cam, RTA_TRACE_COHERENT);
    check_packets("camera packet", ctx, cam, cs, RTA_PACKET_MAX, RTA_PACKET_COMMON_ORIGIN);
    size_t hits = 0;
    for (const RtaHit& h : cs) hits += rtanim::is_hit(h);
    EXPECT(hits > 20 && hits < cam.size(), hits << " camera hits");
    // Occlusion packets equal single occlusion rays.
    const std::vector<uint8_t> occ = ctx.occluded(cam);
    RtaPacket p;
    rtanim::make_packet(cam.data(), cam.size(), p, RTA_PACKET_COMMON_ORIGIN);
    std::array<uint8_t, RTA_PACKET_MAX> pocc{};
    ctx.occluded_packet(p, pocc);
    for (size_t i = 0; i < cam.size(); ++i) {
        EXPECT(pocc[i] == occ[i], "occlusion ray " << i);
        EXPECT(occ[i] == (rtanim::is_hit(cs[i]) ? 1 : 0), "occlusion agrees with the hit of ray " << i);
    }
    // The wrapper refuses to pack more than RTA_PACKET_MAX rays.
    std::vector<RtaRay> many(RTA_PACKET_MAX + 1, cam[0]);
    try {
        rtanim::make_packet(many.data(), many.size(), p);
        fail("make_packet accepted 257 rays");
    } catch (const rtanim::Error& e) {
        EXPECT(e.status() == RTA_ERROR_INVALID_ARGUMENT, e.what());
    }
}


// Every engine's builders give exact results and are reported by stats(); a builder of another
// engine is refused with the library's message.
void test_builders_and_stats() {
    const Mesh m = torus(32, 16, 1.0, 0.35);
    const std::pair<Accel, rtanim::Build> cases[] = {
        {Accel::Bvh, rtanim::Build::SweepSah},      {Accel::Bvh, rtanim::Build::BinnedSah},
        {Accel::Bvh, rtanim::Build::SpatialMedian}, {Accel::Bvh, rtanim::Build::Morton},
        {Accel::KdTree, rtanim::Build::KdExactSah}, {Accel::KdTree, rtanim::Build::KdBinnedSah},
        {Accel::Grid, rtanim::Build::GridBounds},   {Accel::Grid, rtanim::Build::GridOverlap},
    };
    for (const auto& [accel, build] : cases) {
        const std::string label = "build " + std::to_string(static_cast<uint32_t>(build));
        Context ctx(2);
        const ObjectId o = ctx.begin_object(accel, Motion::Static);
        ctx.set_build(o, build);  // on the open object: applies at end_object
        ctx.push_triangles(m.xyz, m.idx);
        ctx.end_object();
        const RtaObjectStats st = ctx.stats(o);
        EXPECT(st.accel == static_cast<RtaAccel>(accel) && st.build == static_cast<RtaBuild>(build),
               label << ": stats report accel " << st.accel << " build " << st.build);
        EXPECT(st.triangles == m.triangles() && st.memory_bytes > 0 && st.sah_cost_at_build > 0, label);
        const InstanceId inst = ctx.instantiate(o);
        ctx.end_frame();
        RefScene scene;
        scene.add(m, m_identity(), o, inst);
        check_all(label, ctx, scene, make_rays(scene.lo, scene.hi, 600, 41));
        const rtanim::Build foreign = accel == Accel::Bvh ? rtanim::Build::KdExactSah : rtanim::Build::Morton;
        expect_error(ctx, RTA_ERROR_INVALID_ARGUMENT, "rta_object_set_build", label + " foreign builder",
                     [&] { ctx.set_build(o, foreign); });
    }
    Context ctx(1);
    expect_error(ctx, RTA_ERROR_UNKNOWN_ID, "rta_object_stats", "stats of no object", [&] { ctx.stats(ObjectId{77}); });
}

// Update strategies follow the vertices exactly; static objects refuse any but Default.
void test_update_strategies() {
    for (rtanim::Update update : {rtanim::Update::Refit, rtanim::Update::Rebuild, rtanim::Update::RefitOrRebuild,
                                  rtanim::Update::AsyncRebuild}) {
        const std::string label = "update " + std::to_string(static_cast<uint32_t>(update));
        Context ctx(2);
        const Mesh m0 = grid(24, 0.0);
        const ObjectId o = ctx.add_mesh(m0.xyz, m0.idx, Accel::Bvh, Motion::Deformable);
        ctx.set_update(o, update);
        if (update == rtanim::Update::RefitOrRebuild) ctx.set_rebuild_threshold(o, 1.0f);
        const InstanceId inst = ctx.instantiate(o);
        ctx.end_frame();
        EXPECT(ctx.stats(o).update == static_cast<RtaUpdate>(update), label << ": stats().update");
        const std::vector<RtaRay> rays = make_rays({-1.2, -1.2, -1.2}, {1.2, 1.2, 1.2}, 600, 43);
        for (int frame = 1; frame <= 3; ++frame) {
            const Mesh m = grid(24, 0.8 * frame);
            ctx.update_vertices(o, m.xyz);
            ctx.end_frame();
            RefScene s;
            s.add(m, m_identity(), o, inst);
            // An asynchronous rebuild may still run: the refitted tree serves meanwhile.
            check_all(label + " frame " + std::to_string(frame), ctx, s, rays);
        }
        EXPECT(ctx.background_failures(o) == 0, label << ": background failures");
        expect_error(ctx, RTA_ERROR_INVALID_ARGUMENT, "rta_object_set_rebuild_threshold", label + " threshold < 1",
                     [&] { ctx.set_rebuild_threshold(o, 0.5f); });
    }
    Context ctx(1);
    const Mesh m = grid(4, 0.0);
    const ObjectId s = ctx.add_mesh(m.xyz, m.idx, Accel::Bvh, Motion::Static);
    ctx.set_update(s, rtanim::Update::Default);
    expect_error(ctx, RTA_ERROR_INVALID_ARGUMENT, "rta_object_set_update", "static refit",
                 [&] { ctx.set_update(s, rtanim::Update::Refit); });
}

// A lazy kd-tree grows as rays arrive and stays exact; grid options keep results exact; the
// BVH refuses both.
void test_lazy_and_grid_options() {
    const Mesh m = torus(96, 48, 1.0, 0.35);
    {
        Context ctx(2);
        const ObjectId o = ctx.begin_object(Accel::KdTree, Motion::Static);
        ctx.set_lazy_build(o);
        ctx.push_triangles(m.xyz, m.idx);
        ctx.end_object();
        const InstanceId inst = ctx.instantiate(o);
        ctx.end_frame();
        const rtanim::BuiltSoFar before = ctx.built_so_far(o);
        RefScene scene;
        scene.add(m, m_identity(), o, inst);
        check_all("lazy kd-tree", ctx, scene, make_rays(scene.lo, scene.hi, 400, 47));
        const rtanim::BuiltSoFar after = ctx.built_so_far(o);
        EXPECT(before.nodes > 0 && after.nodes > before.nodes && after.triangle_refs > before.triangle_refs,
               "lazy build: " << before.nodes << " -> " << after.nodes << " nodes");
        const ObjectId b = ctx.add_mesh(m.xyz, m.idx, Accel::Bvh);
        expect_error(ctx, RTA_ERROR_INVALID_ARGUMENT, "rta_object_set_lazy_build", "lazy BVH",
                     [&] { ctx.set_lazy_build(b, true); });
        expect_error(ctx, RTA_ERROR_INVALID_ARGUMENT, "rta_object_set_grid_options", "grid options of a BVH",
                     [&] { ctx.set_grid_options(b); });
    }
    for (const auto& [density, flags] : {std::pair<float, rtanim::GridFlags>{0.0f, rtanim::GridFlags::Default},
                                         {4.0f, rtanim::GridFlags::None},
                                         {0.5f, rtanim::GridFlags::Macrocells | rtanim::GridFlags::Mailbox}}) {
        Context ctx(2);
        const ObjectId o = ctx.begin_object(Accel::Grid, Motion::Static);
        ctx.set_grid_options(o, density, flags);
        ctx.push_triangles(m.xyz, m.idx);
        ctx.end_object();
        const InstanceId inst = ctx.instantiate(o);
        ctx.end_frame();
        RefScene scene;
        scene.add(m, m_identity(), o, inst);
        check_all("grid " + std::to_string(density), ctx, scene, make_rays(scene.lo, scene.hi, 400, 53));
        expect_error(ctx, RTA_ERROR_INVALID_ARGUMENT, "rta_object_set_grid_options", "negative density",
                     [&] { ctx.set_grid_options(o, -1.0f); });
    }
}

// Counts the rays of `rays` that hit instance `inst`.
size_t hits_on(const Context& ctx, const std::vector<RtaRay>& rays, InstanceId inst) {
    size_t n = 0;
    for (const RtaHit& h : ctx.trace(rays)) n += rtanim::instance_of(h) == inst;
    return n;
}

// rtanim::Object and rtanim::Instance delete / remove what they own, move, release.
void test_owning_handles() {
    static_assert(!std::is_copy_constructible_v<rtanim::Object> && std::is_nothrow_move_constructible_v<rtanim::Object>);
    static_assert(!std::is_copy_assignable_v<rtanim::Instance> && std::is_nothrow_move_assignable_v<rtanim::Instance>);
    static_assert(std::is_nothrow_destructible_v<rtanim::Object> && std::is_nothrow_destructible_v<rtanim::Instance>);
    const Mesh m = torus(16, 8, 1, 0.3);
    const std::vector<RtaRay> rays = make_rays({-1.3, -1.3, -0.4}, {1.3, 1.3, 0.4}, 200, 59);
    Context ctx(1);
    ObjectId kept;
    {
        rtanim::Object obj = ctx.create_object(m.xyz, m.idx);
        EXPECT(obj && obj.context() == ctx.get(), "create_object gives a live handle");
        InstanceId iid;
        {
            rtanim::Instance inst = ctx.create_instance(obj);  // Object converts to ObjectId
            iid = inst;
            ctx.end_frame();
            EXPECT(hits_on(ctx, rays, iid) > 0, "the owned instance is visible");
        }
        ctx.end_frame();
        EXPECT(hits_on(ctx, rays, iid) == 0, "the Instance destructor removed it");
        expect_error(ctx, RTA_ERROR_UNKNOWN_ID, "rta_remove_instance", "removed already",
                     [&] { ctx.remove_instance(iid); });

        // Moves transfer ownership; the moved-from handle is empty and its destructor a no-op.
        rtanim::Instance a = ctx.create_instance(obj, Matrix{1, 0, 0, 5, 0, 1, 0, 0, 0, 0, 1, 0});
        rtanim::Instance b(std::move(a));
        EXPECT(!a && b, "moved-from instance is empty");
        rtanim::Instance c;
        c = std::move(b);
        ctx.end_frame();
        std::vector<RtaRay> shifted = rays;
        for (RtaRay& r : shifted) r.org_x += 5;
        size_t on_c = 0;
        for (size_t k = 0; k < shifted.size(); ++k) {
            const RtaHit h = ctx.trace(rtanim::span<const RtaRay>(&shifted[k], 1))[0];
            if (rtanim::instance_of(h) != c.id()) continue;
            ++on_c;
            const double x = shifted[k].org_x + double(h.t) * shifted[k].dir_x;
            EXPECT(std::fabs(x - 5) < 1.31, "a hit of the instance moved to x = 5 lies at x = " << x);
        }
        EXPECT(on_c > 0, "create_instance with a matrix: no ray hits the moved instance");
        // Deleting the object first removes its instances; c's destructor then fails quietly.
        rtanim::Object other = std::move(obj);
        EXPECT(!obj && other, "moved-from object is empty");
        const ObjectId gone = other.id();
        other.reset();
        EXPECT(!other, "reset empties the handle");
        expect_error(ctx, RTA_ERROR_UNKNOWN_ID, "rta_instantiate", "the object is gone",
                     [&] { ctx.instantiate(gone); });

        rtanim::Object rel = ctx.create_object(m.xyz, m.idx);
        kept = rel.release();
        EXPECT(!rel && kept.valid(), "release gives the id up");
    }  // c's destructor runs here, after its object was deleted: it must not throw
    ctx.instantiate(kept);  // released, so still alive
    ctx.end_frame();

    // Handles keep the C handle: moving the Context does not invalidate them.
    Context from(1);
    rtanim::Object o = from.create_object(m.xyz, m.idx);
    Context to(std::move(from));
    const InstanceId i = to.instantiate(o);
    to.end_frame();
    EXPECT(hits_on(to, rays, i) > 0, "object handle across a Context move");
    o.reset();
    to.end_frame();
    EXPECT(hits_on(to, rays, i) == 0, "reset deleted the object and its instance");
}

// rtanim::span from every kind of contiguous storage, and its size checks.
void test_spans() {
    static_assert(std::is_constructible_v<rtanim::span<const float>, std::vector<float>&>);
    static_assert(std::is_constructible_v<rtanim::span<const float>, const std::vector<float>&>);
    static_assert(!std::is_constructible_v<rtanim::span<float>, const std::vector<float>&>, "const-correct");
    static_assert(!std::is_constructible_v<rtanim::span<const float>, std::vector<double>&>, "no reinterpretation");
    static_assert(!std::is_constructible_v<rtanim::span<const RtaRay>, int>);
    Context ctx(1);
    // One triangle from a C array and std::array, pushed as {pointer, size} views.
    const float xyz[9] = {0, 0, 0, 1, 0, 0, 0, 1, 0};
    const std::array<uint32_t, 3> idx{0, 1, 2};
    const ObjectId o = ctx.begin_object();
    ctx.push_triangles({xyz, 9}, {idx.data(), idx.size()});
    ctx.end_object();
    const ObjectId o2 = ctx.add_mesh(rtanim::span<const float>(xyz), rtanim::span<const uint32_t>(idx), Accel::Bvh,
                                     Motion::Deformable);
    const InstanceId i1 = ctx.instantiate(o);
    ctx.translate(0, 0, -1);
    const InstanceId i2 = ctx.instantiate(o2);
    ctx.end_frame();
    RtaRay r{0.25f, 0.25f, 1, 0, 0, 0, -1, std::numeric_limits<float>::infinity()};
    RtaRay rays[2] = {r, r};
    rays[1].org_x = 3;  // a miss
    RtaHit hits[2];
    ctx.trace(rays, hits);  // C arrays
    EXPECT(rtanim::instance_of(hits[0]) == i1 && std::fabs(hits[0].t - 1) < 1e-6f && !rtanim::is_hit(hits[1]),
           "span trace: t " << hits[0].t);
    std::array<uint8_t, 2> occ{};
    ctx.occluded(rays, occ);
    EXPECT(occ[0] == 1 && occ[1] == 0, "span occluded");
    rays[0].tnear = 1.5f;  // past the first triangle: the second, one unit further
    std::vector<RtaHit> hv(2);
    ctx.trace(rtanim::span<const RtaRay>(rays, 1), hv);  // a longer output is fine
    EXPECT(rtanim::instance_of(hv[0]) == i2 && std::fabs(hv[0].t - 2) < 1e-6f, "tnear skips the first");
    // Outputs shorter than the rays are refused before the library is called.
    try {
        ctx.trace(rays, rtanim::span<RtaHit>(hits, 1));
        fail("trace accepted 1 hit for 2 rays");
    } catch (const rtanim::Error& e) {
        EXPECT(e.status() == RTA_ERROR_INVALID_ARGUMENT && std::strcmp(e.call(), "rta_trace") == 0, e.what());
    }
    try {
        ctx.occluded(rays, rtanim::span<uint8_t>(occ.data(), 1));
        fail("occluded accepted 1 result for 2 rays");
    } catch (const rtanim::Error& e) {
        EXPECT(e.status() == RTA_ERROR_INVALID_ARGUMENT, e.what());
    }
    // A flat view whose size is not a multiple of 3 is refused.
    try {
        ctx.update_vertices(o2, rtanim::span<const float>(xyz, 8));
        fail("update_vertices accepted 8 floats");
    } catch (const rtanim::Error& e) {
        EXPECT(e.status() == RTA_ERROR_INVALID_ARGUMENT, e.what());
    }
    RtaPacket p;
    rtanim::make_packet(rtanim::span<const RtaRay>(rays), p);
    EXPECT(p.count == 2 && p.org_x[1] == 3, "make_packet from a span");
#if __cplusplus >= 202002L
    // std::span goes in and comes out.
    const std::vector<float> moved = {0, 0, 0.5f, 1, 0, 0.5f, 0, 1, 0.5f};
    ctx.update_vertices(o2, std::span<const float>(moved));
    ctx.end_frame();
    rays[0].tnear = 1.2f;  // past the first triangle still: the moved one, now at z = -0.5
    std::vector<RtaHit> out(2);
    ctx.trace(std::span<const RtaRay>(rays), std::span<RtaHit>(out));
    EXPECT(rtanim::instance_of(out[0]) == i2 && std::fabs(out[0].t - 1.5f) < 1e-6f, "std::span: t " << out[0].t);
    const std::span<const float> back = rtanim::span<const float>(moved);
    EXPECT(back.data() == moved.data() && back.size() == moved.size(), "rtanim::span -> std::span");
#endif
}


// ----- instance masks, hit filters, the error callback ---------------------------------------

// Filters every third triangle out of `m` (placed with `xf`) and checks single rays, packets
// and occlusion against the brute force without those triangles; the filter must also have
// changed something, and seen consistent arguments.
void check_filtered(const std::string& label, const Mesh& m, Accel accel, const M34& xf, size_t n_rays) {
    Context ctx(2);
    const ObjectId o = ctx.add_mesh(m.xyz, m.idx, accel);
    const InstanceId inst = ctx.create_instance(o, to_float(xf)).release();
    ctx.end_frame();
    const auto keep = [](uint32_t prim) { return prim % 3 != 0; };
    RefScene scene;
    scene.add(m, xf, o, inst, keep);
    const std::vector<RtaRay> rays = make_rays(scene.lo, scene.hi, n_rays, 23);
    const std::vector<RtaHit> plain = ctx.trace(rays);
    std::atomic<size_t> calls{0}, inconsistent{0};
    ctx.set_filter(o, [&](const RtaRay& r, const RtaHit& h) {
        ++calls;
        if (r.tfar != h.t || !(h.t > r.tnear) || h.instance_id != inst.value) ++inconsistent;
        return keep(h.prim_id);
    });
    EXPECT(calls == 0 && std::memcmp(ctx.trace(rays).data(), plain.data(), plain.size() * sizeof(RtaHit)) == 0,
           label << ": the filter applies before end_frame");
    ctx.end_frame();
    check_all(label, ctx, scene, rays);
    EXPECT(calls > 0 && inconsistent == 0, label << ": " << inconsistent << " of " << calls << " calls inconsistent");
    size_t dropped_first = 0;
    for (const RtaHit& h : plain) dropped_first += rtanim::is_hit(h) && !keep(h.prim_id);
    EXPECT(dropped_first > 0, label << ": no ray hit a dropped triangle first; the test proves nothing");
}

void test_filters() {
    const Mesh t = torus(48, 24, 1.0, 0.35);
    const M34 xf = m_mul(m_translate(0.3, 0, 0), m_rotate(40, {1, 0, 0}));
    check_filtered("filtered torus/bvh", t, Accel::Bvh, xf, 1500);
    check_filtered("filtered torus/kdtree", t, Accel::KdTree, xf, 1500);
    check_filtered("filtered torus/grid", t, Accel::Grid, xf, 1500);
    check_filtered("filtered bunny/bvh", read_off(scenes_dir() + "/bunny.off"), Accel::Bvh, m_identity(), 600);
}

struct Boom {
    uint32_t prim;
};

void test_filter_lifetime_and_exceptions() {
    const Mesh m = torus(24, 12, 1.0, 0.35);
    std::optional<Context> holder(std::in_place, 1);
    const ObjectId o = holder->add_mesh(m.xyz, m.idx);
    holder->instantiate(o);
    holder->end_frame();
    const std::vector<RtaRay> rays = make_rays({-1.4, -1.4, -0.4}, {1.4, 1.4, 0.4}, 300, 5);
    const std::vector<RtaHit> plain = holder->trace(rays);
    const auto count_hits = [](const std::vector<RtaHit>& hs) {
        return std::count_if(hs.begin(), hs.end(), [](const RtaHit& h) { return rtanim::is_hit(h); });
    };
    const auto same_as_plain = [&](const Context& c) {
        const std::vector<RtaHit> hs = c.trace(rays);
        return std::memcmp(hs.data(), plain.data(), plain.size() * sizeof(RtaHit)) == 0;
    };
    EXPECT(count_hits(plain) * 6 > static_cast<long>(rays.size()), count_hits(plain) << " hits of " << rays.size());

    // The callables are temporaries: the Context keeps them, the replaced one included, which
    // the committed frame still calls; and a move keeps them where the library points.
    auto calls = std::make_shared<std::atomic<int>>(0);
    holder->set_filter(o, [calls](const RtaRay&, const RtaHit&) { return ++*calls, false; });
    holder->end_frame();
    holder->set_filter(o, [](const RtaRay&, const RtaHit&) { return true; });
    Context ctx = std::move(*holder);
    holder.reset();
    EXPECT(count_hits(ctx.trace(rays)) == 0 && *calls > 0, "the committed frame keeps its filter");
    std::vector<uint8_t> occ = ctx.occluded(rays);
    EXPECT(std::count(occ.begin(), occ.end(), 1) == 0, "occlusion keeps the filter too");
    ctx.end_frame();
    EXPECT(same_as_plain(ctx), "the replacement accepts everything");
    ctx.set_filter(o, [](const RtaRay&, const RtaHit&) { return false; });
    ctx.end_frame();
    ctx.set_filter(o, nullptr);
    EXPECT(count_hits(ctx.trace(rays)) == 0, "removal applies at end_frame");
    ctx.end_frame();
    EXPECT(same_as_plain(ctx), "removed");

    // An exception rejects the candidate and comes out of the tracing member, whatever it is,
    // and the filter is not called again within that call.
    std::atomic<int> n{0};
    ctx.set_filter(o, [&n](const RtaRay&, const RtaHit& h) {
        if (++n == 5) throw Boom{h.prim_id};
        return true;
    });
    ctx.end_frame();
    RtaPacket packet;
    rtanim::make_packet(rays.data(), std::min<size_t>(rays.size(), RTA_PACKET_MAX), packet);
    RtaPacketHit phit;
    std::array<uint8_t, RTA_PACKET_MAX> pocc{};
    const std::pair<const char*, std::function<void()>> calls_of[] = {
        {"trace", [&] { ctx.trace(rays); }},
        {"trace masked", [&] { ctx.trace(rays, 0, 1); }},
        {"occluded", [&] { ctx.occluded(rays); }},
        {"trace_packet", [&] { ctx.trace_packet(packet, phit); }},
        {"occluded_packet masked", [&] { ctx.occluded_packet(packet, pocc, 3); }},
    };
    for (const auto& [what, call] : calls_of) {
        n = 0;
        bool caught = false;
        try {
            call();
        } catch (const Boom& b) {
            caught = b.prim < m.triangles();
        }
        EXPECT(caught && n == 5, what << ": Boom not rethrown, or the filter called " << n << " times");
    }
    n = 100;  // past the throwing call: the context traces as before, nothing left pending
    EXPECT(same_as_plain(ctx), "after the exceptions");

    // On threads: only the thread whose filter throws sees the exception.
    thread_local bool throw_here = false;
    ctx.set_filter(o, [](const RtaRay&, const RtaHit&) {
        if (throw_here) throw std::runtime_error("mine");
        return true;
    });
    ctx.end_frame();
    std::string results[3];
    std::vector<std::thread> threads;
    for (int k = 0; k < 3; ++k)
        threads.emplace_back([&, k] {
            throw_here = k == 0;
            try {
                for (int i = 0; i < 10; ++i)
                    if (!same_as_plain(ctx)) results[k] = "different hits";
                if (results[k].empty()) results[k] = "ok";
            } catch (const std::runtime_error& e) {
                results[k] = e.what();
            }
        });
    for (std::thread& t : threads) t.join();
    EXPECT(results[0] == "mine" && results[1] == "ok" && results[2] == "ok",
           results[0] << ", " << results[1] << ", " << results[2]);

    // A filter may trace through the wrapper (its own nested calls just accept).
    thread_local int depth = 0;
    std::atomic<int> nested_hits{0}, nested{0};
    ctx.set_filter(o, [&](const RtaRay& r, const RtaHit& h) {
        if (depth > 0) return true;
        RtaRay again = r;
        again.tfar = r.tfar * 1.01f;
        ++depth;
        const RtaHit inner = ctx.trace(rtanim::span<const RtaRay>(&again, 1))[0];
        --depth;
        ++nested;
        nested_hits += rtanim::is_hit(inner) && inner.t <= h.t;
        return true;
    });
    ctx.end_frame();
    EXPECT(same_as_plain(ctx) && nested > 0 && nested == nested_hits, nested_hits << " of " << nested);
}

void test_masks() {
    const Mesh m = torus(32, 16, 1.0, 0.35);
    Context ctx(2);
    const ObjectId o = ctx.add_mesh(m.xyz, m.idx);
    const std::pair<M34, uint32_t> placed[] = {
        {m_identity(), 1},
        {m_mul(m_translate(0.6, 0.3, 0.4), m_rotate(70, {1, 0, 0})), 2},
        {m_mul(m_translate(-0.5, -0.4, -0.3), m_scale(0.8, 0.8, 0.8)), 1 | 4},
    };
    std::vector<InstanceId> insts;
    RefScene all;
    for (const auto& [xf, mask] : placed) {
        insts.push_back(ctx.create_instance(o, to_float(xf)).release());
        ctx.set_instance_mask(insts.back(), mask);
        all.add(m, xf, o, insts.back());
    }
    ctx.end_frame();
    const std::vector<RtaRay> rays = make_rays(all.lo, all.hi, 1500, 31);
    check_all("masks: unmasked", ctx, all, rays);
    for (uint32_t ray_mask : {1u, 2u, 4u, 6u}) {
        RefScene seen;
        for (size_t i = 0; i < insts.size(); ++i)
            if (placed[i].second & ray_mask) seen.add(m, placed[i].first, o, insts[i]);
        // Rays aimed at what the mask sees, so that each case has enough hits.
        check_all("masks: ray mask " + std::to_string(ray_mask), ctx, seen,
                  make_rays(seen.lo, seen.hi, 1000, ray_mask), ray_mask);
    }
    size_t hits = 0;
    for (const RtaHit& h : ctx.trace(rays, 0, 8)) hits += rtanim::is_hit(h);
    EXPECT(hits == 0, hits << " hits for a mask no instance shares");
    // A mask of 0 hides the instance from every ray, from the next frame on.
    ctx.set_instance_mask(insts[1], 0);
    for (const RtaHit& h : ctx.trace(rays, 0, 2)) hits += rtanim::is_hit(h);
    EXPECT(hits > 0, "the mask applies before end_frame");
    ctx.end_frame();
    RefScene rest;
    rest.add(m, placed[0].first, o, insts[0]);
    rest.add(m, placed[2].first, o, insts[2]);
    check_all("masks: instance 1 hidden", ctx, rest, rays);
    expect_error(ctx, RTA_ERROR_UNKNOWN_ID, "rta_set_instance_mask", "mask of an unknown instance",
                 [&] { ctx.set_instance_mask(InstanceId{77}, 1); });
    expect_error(ctx, RTA_ERROR_UNKNOWN_ID, "rta_object_set_filter", "filter of an unknown object",
                 [&] { ctx.set_filter(ObjectId{77}, [](const RtaRay&, const RtaHit&) { return true; }); });
}

// Pose switching: the instance shows the other object from the next frame on; a dynamic
// object's new mesh replaces its old one at the next frame.
void test_poses_and_topology() {
    const Mesh small = torus(24, 12, 0.6, 0.2);
    const Mesh big = torus(40, 16, 1.2, 0.4);
    Context ctx(2);
    const ObjectId a = ctx.add_mesh(small.xyz, small.idx);
    const ObjectId b = ctx.add_mesh(big.xyz, big.idx);
    const InstanceId inst = ctx.create_instance(a, to_float(m_identity())).release();
    ctx.end_frame();
    RefScene first;
    first.add(small, m_identity(), a, inst);
    check_all("poses: first", ctx, first, make_rays(first.lo, first.hi, 800, 5));
    ctx.set_instance_object(inst, b);
    ctx.end_frame();
    RefScene second;
    second.add(big, m_identity(), b, inst);
    check_all("poses: switched", ctx, second, make_rays(second.lo, second.hi, 800, 6));
    expect_error(ctx, RTA_ERROR_UNKNOWN_ID, "rta_set_instance_object", "pose of an unknown object",
                 [&] { ctx.set_instance_object(inst, ObjectId{77}); });

    const ObjectId dyn = ctx.add_mesh(small.xyz, small.idx, rtanim::Accel::Bvh, rtanim::Motion::Dynamic);
    ctx.remove_instance(inst);
    const InstanceId di = ctx.create_instance(dyn, to_float(m_identity())).release();
    ctx.replace_triangles(dyn, big.xyz, big.idx);
    ctx.end_frame();
    RefScene replaced;
    replaced.add(big, m_identity(), dyn, di);
    check_all("topology: replaced", ctx, replaced, make_rays(replaced.lo, replaced.hi, 800, 7));
    expect_error(ctx, RTA_ERROR_INVALID_OPERATION, "rta_replace_triangles", "static object",
                 [&] { ctx.replace_triangles(a, big.xyz, big.idx); });
    const RtaFrameStats s = ctx.frame_stats();
    EXPECT(s.frame == 3 && s.objects == 3 && s.built == 1 && s.rebuilt == 1 && s.instances == 1,
           "frame stats: frame " << s.frame << ", objects " << s.objects << ", built " << s.built
                                 << ", instances " << s.instances);
    EXPECT(s.triangles == big.triangles(), s.triangles << " triangles");
}

struct Strict {
    RtaStatus status;
    std::string message;
};

void test_error_callback() {
    Context ctx(1);
    std::vector<std::pair<RtaStatus, std::string>> seen;
    std::mutex mutex;
    std::vector<std::thread::id> on;
    ctx.set_error_callback([&](RtaStatus s, const std::string& msg) {
        std::lock_guard<std::mutex> lock(mutex);
        seen.emplace_back(s, msg);
        on.push_back(std::this_thread::get_id());
    });
    const std::string m1 = expect_error(ctx, RTA_ERROR_UNKNOWN_ID, "rta_delete_object", "unknown object",
                                        [&] { ctx.delete_object(ObjectId{99}); });
    const RtaRay r{0, 0, 0, 0, 0, 0, 1, 1};
    const std::string m2 = expect_error(ctx, RTA_ERROR_INVALID_ARGUMENT, "rta_trace", "bad flags",
                                        [&] { ctx.trace(rtanim::span<const RtaRay>(&r, 1), 0x80000000u); });
    ctx.end_frame();
    ctx.trace(rtanim::span<const RtaRay>(&r, 1));
    EXPECT(seen.size() == 2, seen.size() << " failures seen");
    if (seen.size() == 2) {
        EXPECT(seen[0].first == RTA_ERROR_UNKNOWN_ID && seen[0].second == m1, seen[0].second);
        EXPECT(seen[1].first == RTA_ERROR_INVALID_ARGUMENT && seen[1].second == m2, seen[1].second);
    }
    std::thread([&] {
        try {
            ctx.pop_matrix();
        } catch (const rtanim::Error&) {
        }
    }).join();
    EXPECT(seen.size() == 3 && seen.back().first == RTA_ERROR_INVALID_OPERATION && on.back() != on.front(),
           "a failure on another thread is reported there");

    // A callable that throws: its exception replaces rtanim::Error, for tracing calls too.
    ctx.set_error_callback([](RtaStatus s, const std::string& msg) { throw Strict{s, msg}; });
    for (int k = 0; k < 2; ++k) {
        try {
            if (k == 0)
                ctx.remove_instance(InstanceId{5});
            else
                ctx.occluded(rtanim::span<const RtaRay>(&r, 1), 0x2);
            fail("no exception");
        } catch (const Strict& e) {
            EXPECT(e.status == (k == 0 ? RTA_ERROR_UNKNOWN_ID : RTA_ERROR_INVALID_ARGUMENT) &&
                       e.message == ctx.last_error(),
                   e.message);
        }
    }
    // A destructor ignores its failure and drops what the callable threw: it must not come
    // out of the next failing call once the callable no longer throws.
    { rtanim::Object gone(ctx.get(), ObjectId{12345}); }
    ctx.set_error_callback([&](RtaStatus s, const std::string& msg) { seen.emplace_back(s, msg); });
    expect_error(ctx, RTA_ERROR_UNKNOWN_ID, "rta_delete_object", "after a dropped exception",
                 [&] { ctx.delete_object(ObjectId{98}); });
    EXPECT(seen.size() == 4, seen.size());
    ctx.set_error_callback(nullptr);
    expect_error(ctx, RTA_ERROR_UNKNOWN_ID, "rta_delete_object", "callback removed",
                 [&] { ctx.delete_object(ObjectId{97}); });
    EXPECT(seen.size() == 4, "a removed callback is not called");
}

}  // namespace

int main(int argc, char** argv) {
    const std::string only = argc > 1 ? argv[1] : "";  // optional: run tests whose name contains this
    const std::pair<const char*, std::function<void()>> tests[] = {
        {"version", test_version},
        {"empty scene and end_frame", test_empty_scene_misses},
        {"static procedural mesh vs brute force", test_static_procedural},
        {"bunny.off vs brute force", test_bunny},
        {"instancing with rotation, scale, mirror; MatrixScope", test_instancing},
        {"deformation + end_frame (refit and rebuild)", test_deformation},
        {"errors throw with the library message", test_errors},
        {"RAII: moves, destructor frees, MatrixScope", test_raii},
        {"packets equal single rays", test_packets},
        {"builders of every engine; stats", test_builders_and_stats},
        {"update strategies; rebuild threshold; background failures", test_update_strategies},
        {"lazy kd-tree and grid options", test_lazy_and_grid_options},
        {"Object and Instance handles", test_owning_handles},
        {"spans (std::span under C++20)", test_spans},
        {"hit filters vs brute force", test_filters},
        {"filter lifetime, exceptions, threads, nesting", test_filter_lifetime_and_exceptions},
        {"instance and ray masks vs brute force", test_masks},
        {"error callback", test_error_callback},
        {"pose switching and topology changes vs brute force", test_poses_and_topology},
    };
    int passed = 0, failed = 0;
    std::printf("rtanim C++ wrapper tests (library %s)\n", rtanim::version().c_str());
    for (const auto& [name, fn] : tests) {
        if (std::string(name).find(only) == std::string::npos) continue;
        g_failures_in_test = 0;
        const auto t0 = std::chrono::steady_clock::now();
        try {
            fn();
        } catch (const rtanim::Error& e) {
            fail(std::string("unexpected rtanim::Error: ") + e.what());
        } catch (const std::exception& e) {
            fail(std::string("unexpected exception: ") + e.what());
        }
        const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
        if (g_failures_in_test == 0) {
            ++passed;
            std::printf("  ok    %-55s %8.0f ms\n", name, ms);
        } else {
            ++failed;
            std::printf("  FAIL  %-55s %8.0f ms (%d failed checks)\n", name, ms, g_failures_in_test);
        }
        std::fflush(stdout);
    }
    std::printf("%d passed, %d failed\n", passed, failed);
    return failed == 0 ? 0 : 1;
}
