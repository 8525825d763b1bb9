/*
 * embree_vs_rtanim: the same rays through rtanim (public C API, include/rtanim.h) and through
 * Intel Embree 3 in one run, side by side. Reports medians and rtanim/Embree speed ratios as
 * Markdown on stdout; progress goes to stderr. A benchmark, not a test: it never judges timings.
 * It exits non-zero only when an API call fails or an input cannot be read.
 *
 *   embree_vs_rtanim [--quick] [--runs N] [--size N] [--copies N] [--only LIST]
 *                    [--accel bvh,kd,grid] [--robust] [--verbose] [--scenes DIR] [--ppm DIR]
 *
 * Scenes: bunny.off, armadillo.off (from DIR) and "tiled": N copies of the bunny in a grid,
 * pushed as ONE rtanim object / ONE Embree geometry. See bench/README.md for what each row means.
 * rtanim traces each scene through a BVH object, a kd-tree object (RTA_ACCEL_KDTREE) and, with
 * --accel bvh,kd,grid, a uniform grid object (RTA_ACCEL_GRID), each with its engine's default
 * builder (--accel picks any of them; default bvh,kd: the grid's slow rays would more than
 * double the full run's tracing time). Every Embree measurement is shared by all their rows,
 * and each non-BVH row also gets its speed over the BVH row's on the same rays. The grid traces
 * the primary rta_trace and 16x16 packet rows twice more, without macrocells and without
 * mailboxing (rta_object_set_grid_options), to show what each is worth.
 *
 * Threads: rtanim and Embree build with 2 threads (rta_context_new(2); rtcNewDevice("threads=2")).
 * All tracing runs single-threaded on the main thread, so ray rates are per core.
 */
#define _POSIX_C_SOURCE 200809L
#include <embree3/rtcore.h>

#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "rtanim.h"

/* ------------------------------------------------------------------------------------------ */
/* Utilities                                                                                  */

static double now_s(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static void die(const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    fprintf(stderr, "embree_vs_rtanim: error: ");
    vfprintf(stderr, fmt, ap);
    fprintf(stderr, "\n");
    va_end(ap);
    exit(1);
}

static double g_start;

static void note(const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    fprintf(stderr, "embree_vs_rtanim: [%6.1f s] ", now_s() - g_start);
    vfprintf(stderr, fmt, ap);
    fprintf(stderr, "\n");
    va_end(ap);
}

static void *xmalloc(size_t n) {
    void *p = malloc(n ? n : 1);
    if (!p) die("out of memory (%zu bytes)", n);
    return p;
}

static void *xaligned(size_t align, size_t n) {
    size_t rounded = (n + align - 1) / align * align;
    void *p = aligned_alloc(align, rounded ? rounded : align);
    if (!p) die("out of memory (%zu bytes)", n);
    return p;
}

/* Any rtanim call: a failure is a library or usage error and stops the bench. */
static RtaContext *g_rta_err_ctx;
#define RTA_CHECK(call)                                                                      \
    do {                                                                                     \
        RtaStatus st_ = (call);                                                              \
        if (st_ != RTA_OK)                                                                   \
            die("%s:%d: %s returned %d: %s", __FILE__, __LINE__, #call, (int)st_,            \
                rta_last_error(g_rta_err_ctx));                                              \
    } while (0)

static void embree_error(void *user, enum RTCError code, const char *msg) {
    (void)user;
    die("Embree error %d: %s", (int)code, msg ? msg : "(no message)");
}

static int cmp_double(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* Median of n values (mean of the middle two for even n); sorts a copy. */
static double median(const double *v, int n) {
    double tmp[64];
    if (n <= 0) return NAN;
    if (n > 64) n = 64;
    memcpy(tmp, v, (size_t)n * sizeof *v);
    qsort(tmp, (size_t)n, sizeof *tmp, cmp_double);
    return (n % 2) ? tmp[n / 2] : 0.5 * (tmp[n / 2 - 1] + tmp[n / 2]);
}

/* splitmix64: fixed seed, so every run and both engines see the same random rays. */
static uint64_t rng_next(uint64_t *s) {
    uint64_t z = (*s += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
}
static float rng_float(uint64_t *s) { return (float)(rng_next(s) >> 40) * (1.0f / 16777216.0f); }

typedef struct { float x, y, z; } V3;
static V3 v3(float x, float y, float z) { V3 r = {x, y, z}; return r; }
static V3 vadd(V3 a, V3 b) { return v3(a.x + b.x, a.y + b.y, a.z + b.z); }
static V3 vsub(V3 a, V3 b) { return v3(a.x - b.x, a.y - b.y, a.z - b.z); }
static V3 vmul(V3 a, float s) { return v3(a.x * s, a.y * s, a.z * s); }
static float vdot(V3 a, V3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
static V3 vcross(V3 a, V3 b) {
    return v3(a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x);
}
static float vlen(V3 a) { return sqrtf(vdot(a, a)); }
static V3 vnorm(V3 a) { float l = vlen(a); return l > 0 ? vmul(a, 1.0f / l) : a; }

/* ------------------------------------------------------------------------------------------ */
/* Meshes                                                                                     */

typedef struct {
    char name[64];
    float *v;       /* 3 * nv floats, plus 4 floats of padding (Embree reads 16 bytes per vertex) */
    uint32_t nv;
    uint32_t *idx;  /* 3 * nt */
    uint32_t nt;
    V3 lo, hi;
} Mesh;

static void mesh_bounds(Mesh *m) {
    m->lo = v3(INFINITY, INFINITY, INFINITY);
    m->hi = v3(-INFINITY, -INFINITY, -INFINITY);
    for (uint32_t i = 0; i < m->nv; i++) {
        const float *p = m->v + 3 * (size_t)i;
        m->lo.x = fminf(m->lo.x, p[0]); m->hi.x = fmaxf(m->hi.x, p[0]);
        m->lo.y = fminf(m->lo.y, p[1]); m->hi.y = fmaxf(m->hi.y, p[1]);
        m->lo.z = fminf(m->lo.z, p[2]); m->hi.z = fmaxf(m->hi.z, p[2]);
    }
}

/* Next whitespace-separated token of an OFF file, skipping '#' comments. */
static char *off_token(char **cur) {
    char *p = *cur;
    for (;;) {
        while (*p == ' ' || *p == '\t' || *p == '\r' || *p == '\n') p++;
        if (*p == '#') {
            while (*p && *p != '\n') p++;
            continue;
        }
        break;
    }
    if (!*p) { *cur = p; return NULL; }
    char *start = p;
    while (*p && *p != ' ' && *p != '\t' && *p != '\r' && *p != '\n' && *p != '#') p++;
    if (*p && *p != '#') *p++ = '\0';
    else if (*p == '#') { /* comment glued to a token: terminate here, comment skipped next */
        char *q = p;
        while (*q && *q != '\n') q++;
        *p = '\0';
        p = q;
    }
    *cur = p;
    return start;
}

static long off_long(char **cur, const char *path) {
    char *t = off_token(cur), *end;
    if (!t) die("%s: unexpected end of file", path);
    errno = 0;
    long v = strtol(t, &end, 10);
    if (*end || errno) die("%s: bad integer '%s'", path, t);
    return v;
}

static float off_float(char **cur, const char *path) {
    char *t = off_token(cur), *end;
    if (!t) die("%s: unexpected end of file", path);
    float v = strtof(t, &end);
    if (*end || !isfinite(v)) die("%s: bad number '%s'", path, t);
    return v;
}

/* Reads an OFF file; polygons are split into triangle fans. */
static Mesh load_off(const char *path, const char *name) {
    FILE *f = fopen(path, "rb");
    if (!f) die("cannot open %s: %s", path, strerror(errno));
    fseek(f, 0, SEEK_END);
    long size = ftell(f);
    fseek(f, 0, SEEK_SET);
    char *buf = xmalloc((size_t)size + 1);
    if (fread(buf, 1, (size_t)size, f) != (size_t)size) die("cannot read %s", path);
    buf[size] = '\0';
    fclose(f);

    char *cur = buf;
    char *magic = off_token(&cur);
    if (!magic || strcmp(magic, "OFF") != 0) die("%s: not an OFF file", path);
    long nv = off_long(&cur, path), nf = off_long(&cur, path);
    (void)off_long(&cur, path); /* edges */
    if (nv <= 0 || nf <= 0 || nv > 100000000 || nf > 100000000) die("%s: bad counts", path);

    Mesh m;
    memset(&m, 0, sizeof m);
    snprintf(m.name, sizeof m.name, "%s", name);
    m.nv = (uint32_t)nv;
    m.v = xmalloc((3 * (size_t)nv + 4) * sizeof(float));
    for (long i = 0; i < 3 * nv; i++) m.v[i] = off_float(&cur, path);
    memset(m.v + 3 * (size_t)nv, 0, 4 * sizeof(float));

    size_t cap = 2 * (size_t)nf, nt = 0;
    m.idx = xmalloc(3 * cap * sizeof(uint32_t));
    for (long i = 0; i < nf; i++) {
        long n = off_long(&cur, path);
        if (n < 3 || n > 1000) die("%s: face %ld has %ld vertices", path, i, n);
        long first = off_long(&cur, path), prev = off_long(&cur, path);
        for (long k = 2; k < n; k++) {
            long c = off_long(&cur, path);
            if (first < 0 || prev < 0 || c < 0 || first >= nv || prev >= nv || c >= nv)
                die("%s: face %ld has an index out of range", path, i);
            if (nt == cap) {
                cap *= 2;
                m.idx = realloc(m.idx, 3 * cap * sizeof(uint32_t));
                if (!m.idx) die("out of memory");
            }
            m.idx[3 * nt] = (uint32_t)first;
            m.idx[3 * nt + 1] = (uint32_t)prev;
            m.idx[3 * nt + 2] = (uint32_t)c;
            nt++;
            prev = c;
        }
    }
    m.nt = (uint32_t)nt;
    free(buf);
    mesh_bounds(&m);
    return m;
}

/* `copies` copies of `src` in a grid on the x-z plane (as close to square as the count allows
 * with full rows), all in one vertex and one index array: one object, one build. */
static Mesh tile_mesh(const Mesh *src, int copies) {
    int nx = (int)floor(sqrt((double)copies));
    while (nx > 1 && copies % nx) nx--;
    int nz = copies / nx; /* the longer side runs away from the camera */
    V3 ext = vsub(src->hi, src->lo);
    float sx = ext.x * 1.1f, sz = ext.z * 1.1f;

    Mesh m;
    memset(&m, 0, sizeof m);
    snprintf(m.name, sizeof m.name, "tiled %dx bunny (%dx%d)", copies, nx, nz);
    size_t nv = (size_t)src->nv * (size_t)copies, nt = (size_t)src->nt * (size_t)copies;
    if (nv > UINT32_MAX || nt > UINT32_MAX) die("too many copies");
    m.nv = (uint32_t)nv;
    m.nt = (uint32_t)nt;
    m.v = xmalloc((3 * nv + 4) * sizeof(float));
    m.idx = xmalloc(3 * nt * sizeof(uint32_t));
    for (int c = 0; c < copies; c++) {
        float dx = (float)(c % nx) * sx, dz = (float)(c / nx) * sz;
        float *dv = m.v + 3 * (size_t)c * src->nv;
        for (uint32_t i = 0; i < src->nv; i++) {
            dv[3 * i] = src->v[3 * i] + dx;
            dv[3 * i + 1] = src->v[3 * i + 1];
            dv[3 * i + 2] = src->v[3 * i + 2] + dz;
        }
        uint32_t *di = m.idx + 3 * (size_t)c * src->nt;
        uint32_t base = (uint32_t)c * src->nv;
        for (size_t i = 0; i < 3 * (size_t)src->nt; i++) di[i] = src->idx[i] + base;
    }
    memset(m.v + 3 * nv, 0, 4 * sizeof(float));
    mesh_bounds(&m);
    return m;
}

static void mesh_free(Mesh *m) {
    free(m->v);
    free(m->idx);
    memset(m, 0, sizeof *m);
}

/* Deformed copy of the positions: a smooth wave of amplitude 1.5% of the bounding radius. */
static void deform(const Mesh *m, float phase, float *out) {
    V3 ext = vsub(m->hi, m->lo);
    float r = 0.5f * vlen(ext), a = 0.015f * r;
    float k = 2.0f * 3.14159265f / (0.25f * r * 2.0f);
    for (uint32_t i = 0; i < m->nv; i++) {
        const float *p = m->v + 3 * (size_t)i;
        out[3 * i] = p[0] + a * sinf(k * p[1] + phase);
        out[3 * i + 1] = p[1] + a * sinf(k * p[2] + 1.7f * phase);
        out[3 * i + 2] = p[2] + a * sinf(k * p[0] + 2.3f * phase);
    }
}

/* ------------------------------------------------------------------------------------------ */
/* Ray sets and results                                                                       */

typedef struct {
    RtaRay *r;  /* AoS, the common input for both engines */
    size_t n;
    int common_origin;  /* all rays share the origin of ray 0 (primary rays) */
} RaySet;

typedef struct {
    uint32_t *prim;  /* RTA_INVALID_ID / RTC_INVALID_GEOMETRY_ID (both UINT32_MAX) on a miss */
    float *t;
    uint8_t *occ;
} Result;

static Result result_new(size_t n) {
    Result r;
    r.prim = xmalloc(n * sizeof(uint32_t));
    r.t = xmalloc(n * sizeof(float));
    r.occ = xmalloc(n);
    return r;
}
static void result_free(Result *r) { free(r->prim); free(r->t); free(r->occ); }

/* Pixel order of TxT tiles over a WxW image (row-major tiles, row-major inside a tile). */
static uint32_t *tile_order(int w, int t) {
    uint32_t *o = xmalloc((size_t)w * w * sizeof(uint32_t));
    size_t k = 0;
    for (int ty = 0; ty < w; ty += t)
        for (int tx = 0; tx < w; tx += t)
            for (int y = ty; y < ty + t && y < w; y++)
                for (int x = tx; x < tx + t && x < w; x++) o[k++] = (uint32_t)(y * w + x);
    return o;
}

static uint32_t *identity_order(size_t n) {
    uint32_t *o = xmalloc(n * sizeof(uint32_t));
    for (size_t i = 0; i < n; i++) o[i] = (uint32_t)i;
    return o;
}

/* Morton (Z-order) index -> (x, y). */
static void morton_decode(uint32_t code, uint32_t *x, uint32_t *y) {
    uint32_t a = 0, b = 0;
    for (int i = 0; i < 16; i++) {
        a |= ((code >> (2 * i)) & 1u) << i;
        b |= ((code >> (2 * i + 1)) & 1u) << i;
    }
    *x = a;
    *y = b;
}

/* ------------------------------------------------------------------------------------------ */
/* The engines                                                                                */

typedef struct {
    RtaContext *rt;      /* the tracing context: one static object, one identity instance */
    RTCScene em;         /* the Embree scene for tracing (MEDIUM quality) */
    RtaHit *hits;        /* scratch, one per ray */
    RtaPacket *pkt;
    RtaPacketHit *pkt_hit;
    struct RTCRayHit16 *rh16;
    struct RTCRay16 *r16;
    int *valid16;        /* 16 ints, 64-byte aligned */
} Engines;

typedef double (*TraceFn)(Engines *e, const RaySet *rs, const uint32_t *order, int chunk,
                          Result *out);

/* rtanim closest hit: rta_trace on consecutive chunks (image rows for primary rays). */
static double rt_trace_flags(Engines *e, const RaySet *rs, int chunk, uint32_t flags,
                             Result *out) {
    double t0 = now_s();
    for (size_t i = 0; i < rs->n; i += (size_t)chunk) {
        size_t n = rs->n - i < (size_t)chunk ? rs->n - i : (size_t)chunk;
        RTA_CHECK(rta_trace(e->rt, rs->r + i, e->hits + i, n, flags));
    }
    double t1 = now_s();
    for (size_t i = 0; i < rs->n; i++) {
        out->prim[i] = e->hits[i].prim_id;
        out->t[i] = e->hits[i].t;
    }
    return t1 - t0;
}

static double rt_occluded_flags(Engines *e, const RaySet *rs, int chunk, uint32_t flags,
                                Result *out) {
    double t0 = now_s();
    for (size_t i = 0; i < rs->n; i += (size_t)chunk) {
        size_t n = rs->n - i < (size_t)chunk ? rs->n - i : (size_t)chunk;
        RTA_CHECK(rta_occluded(e->rt, rs->r + i, out->occ + i, n, flags));
    }
    return now_s() - t0;
}

static double rt_trace1(Engines *e, const RaySet *rs, const uint32_t *order, int chunk,
                        Result *out) {
    (void)order;
    return rt_trace_flags(e, rs, chunk, 0, out);
}

/* The same with RTA_TRACE_COHERENT: the library groups the rays into packets itself. */
static double rt_trace_coh(Engines *e, const RaySet *rs, const uint32_t *order, int chunk,
                           Result *out) {
    (void)order;
    return rt_trace_flags(e, rs, chunk, RTA_TRACE_COHERENT, out);
}

static double rt_occluded1(Engines *e, const RaySet *rs, const uint32_t *order, int chunk,
                           Result *out) {
    (void)order;
    return rt_occluded_flags(e, rs, chunk, 0, out);
}

static double rt_occluded_coh(Engines *e, const RaySet *rs, const uint32_t *order, int chunk,
                              Result *out) {
    (void)order;
    return rt_occluded_flags(e, rs, chunk, RTA_TRACE_COHERENT, out);
}

static void rt_fill_packet(RtaPacket *p, const RaySet *rs, const uint32_t *ord, size_t n) {
    p->count = (uint32_t)n;
    p->flags = rs->common_origin ? RTA_PACKET_COMMON_ORIGIN : 0;
    for (size_t j = 0; j < n; j++) {
        const RtaRay *r = &rs->r[ord[j]];
        p->org_x[j] = r->org_x; p->org_y[j] = r->org_y; p->org_z[j] = r->org_z;
        p->dir_x[j] = r->dir_x; p->dir_y[j] = r->dir_y; p->dir_z[j] = r->dir_z;
        p->tnear[j] = r->tnear; p->tfar[j] = r->tfar;
    }
}

/* rtanim packets: `chunk` consecutive rays of `order` per rta_trace_packet call. */
static double rt_trace_pkt(Engines *e, const RaySet *rs, const uint32_t *order, int chunk,
                           Result *out) {
    double t0 = now_s();
    for (size_t i = 0; i < rs->n; i += (size_t)chunk) {
        size_t n = rs->n - i < (size_t)chunk ? rs->n - i : (size_t)chunk;
        const uint32_t *ord = order + i;
        rt_fill_packet(e->pkt, rs, ord, n);
        RTA_CHECK(rta_trace_packet(e->rt, e->pkt, e->pkt_hit));
        for (size_t j = 0; j < n; j++) {
            out->prim[ord[j]] = e->pkt_hit->prim_id[j];
            out->t[ord[j]] = e->pkt_hit->t[j];
        }
    }
    return now_s() - t0;
}

static double rt_occluded_pkt(Engines *e, const RaySet *rs, const uint32_t *order, int chunk,
                              Result *out) {
    uint8_t occ[RTA_PACKET_MAX];
    double t0 = now_s();
    for (size_t i = 0; i < rs->n; i += (size_t)chunk) {
        size_t n = rs->n - i < (size_t)chunk ? rs->n - i : (size_t)chunk;
        const uint32_t *ord = order + i;
        rt_fill_packet(e->pkt, rs, ord, n);
        RTA_CHECK(rta_occluded_packet(e->rt, e->pkt, occ));
        for (size_t j = 0; j < n; j++) out->occ[ord[j]] = occ[j];
    }
    return now_s() - t0;
}

static void em_fill1(struct RTCRay *d, const RtaRay *r) {
    d->org_x = r->org_x; d->org_y = r->org_y; d->org_z = r->org_z; d->tnear = r->tnear;
    d->dir_x = r->dir_x; d->dir_y = r->dir_y; d->dir_z = r->dir_z; d->time = 0.0f;
    d->tfar = r->tfar; d->mask = 0xFFFFFFFFu; d->id = 0; d->flags = 0;
}

/* Embree closest hit: rtcIntersect1 per ray, in the same order as rt_trace1. */
static double em_intersect1(Engines *e, const RaySet *rs, const uint32_t *order, int chunk,
                            Result *out) {
    (void)order; (void)chunk;
    struct RTCIntersectContext ctx;
    rtcInitIntersectContext(&ctx);
    if (rs->common_origin) ctx.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
    double t0 = now_s();
    for (size_t i = 0; i < rs->n; i++) {
        struct RTCRayHit rh;
        em_fill1(&rh.ray, &rs->r[i]);
        rh.ray.id = (unsigned)i;
        rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
        rh.hit.primID = RTC_INVALID_GEOMETRY_ID;
        rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
        rtcIntersect1(e->em, &ctx, &rh);
        int hit = rh.hit.geomID != RTC_INVALID_GEOMETRY_ID;
        out->prim[i] = hit ? rh.hit.primID : UINT32_MAX;
        out->t[i] = hit ? rh.ray.tfar : INFINITY;
    }
    return now_s() - t0;
}

static double em_occluded1(Engines *e, const RaySet *rs, const uint32_t *order, int chunk,
                           Result *out) {
    (void)order; (void)chunk;
    struct RTCIntersectContext ctx;
    rtcInitIntersectContext(&ctx);
    double t0 = now_s();
    for (size_t i = 0; i < rs->n; i++) {
        struct RTCRay r;
        em_fill1(&r, &rs->r[i]);
        r.id = (unsigned)i;
        rtcOccluded1(e->em, &ctx, &r);
        out->occ[i] = r.tfar == -INFINITY;
    }
    return now_s() - t0;
}

static void em_fill16(struct RTCRay16 *d, int *valid, const RaySet *rs, const uint32_t *ord,
                      size_t n) {
    for (size_t j = 0; j < 16; j++) {
        if (j < n) {
            const RtaRay *r = &rs->r[ord[j]];
            d->org_x[j] = r->org_x; d->org_y[j] = r->org_y; d->org_z[j] = r->org_z;
            d->tnear[j] = r->tnear;
            d->dir_x[j] = r->dir_x; d->dir_y[j] = r->dir_y; d->dir_z[j] = r->dir_z;
            d->tfar[j] = r->tfar;
            valid[j] = -1;
        } else {
            d->org_x[j] = d->org_y[j] = d->org_z[j] = 0.0f;
            d->dir_x[j] = d->dir_y[j] = 0.0f;
            d->dir_z[j] = 1.0f;
            d->tnear[j] = 0.0f;
            d->tfar[j] = -INFINITY;
            valid[j] = 0;
        }
        d->time[j] = 0.0f;
        d->mask[j] = 0xFFFFFFFFu;
        d->id[j] = (unsigned)j;
        d->flags[j] = 0;
    }
}

/* Embree 16-wide packets: `chunk` must be 16 (4x4 tiles of primary rays, or 16 consecutive
 * secondary rays); a short last chunk is masked with `valid`. */
static double em_intersect16(Engines *e, const RaySet *rs, const uint32_t *order, int chunk,
                             Result *out) {
    (void)chunk;
    struct RTCIntersectContext ctx;
    rtcInitIntersectContext(&ctx);
    if (rs->common_origin) ctx.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
    struct RTCRayHit16 *rh = e->rh16;
    double t0 = now_s();
    for (size_t i = 0; i < rs->n; i += 16) {
        size_t n = rs->n - i < 16 ? rs->n - i : 16;
        const uint32_t *ord = order + i;
        em_fill16(&rh->ray, e->valid16, rs, ord, n);
        for (int j = 0; j < 16; j++) {
            rh->hit.geomID[j] = RTC_INVALID_GEOMETRY_ID;
            rh->hit.primID[j] = RTC_INVALID_GEOMETRY_ID;
            rh->hit.instID[0][j] = RTC_INVALID_GEOMETRY_ID;
        }
        rtcIntersect16(e->valid16, e->em, &ctx, rh);
        for (size_t j = 0; j < n; j++) {
            int hit = rh->hit.geomID[j] != RTC_INVALID_GEOMETRY_ID;
            out->prim[ord[j]] = hit ? rh->hit.primID[j] : UINT32_MAX;
            out->t[ord[j]] = hit ? rh->ray.tfar[j] : INFINITY;
        }
    }
    return now_s() - t0;
}

static double em_occluded16(Engines *e, const RaySet *rs, const uint32_t *order, int chunk,
                            Result *out) {
    (void)chunk;
    struct RTCIntersectContext ctx;
    rtcInitIntersectContext(&ctx);
    struct RTCRay16 *r = e->r16;
    double t0 = now_s();
    for (size_t i = 0; i < rs->n; i += 16) {
        size_t n = rs->n - i < 16 ? rs->n - i : 16;
        const uint32_t *ord = order + i;
        em_fill16(r, e->valid16, rs, ord, n);
        rtcOccluded16(e->valid16, e->em, &ctx, r);
        for (size_t j = 0; j < n; j++) out->occ[ord[j]] = r->tfar[j] == -INFINITY;
    }
    return now_s() - t0;
}

/* ------------------------------------------------------------------------------------------ */
/* Output                                                                                     */

typedef struct {
    char name[200];
    char rt[48], em[48], ratio[24], vs_bvh[24];
} Row;

typedef struct {
    Row rows[80];
    int n;
} Table;

static void fmt_ratio(char *out, size_t n, double ratio) {
    if (isfinite(ratio)) snprintf(out, n, "%.2f", ratio);
    else snprintf(out, n, "-");
}

/* `vs_bvh`: a kd-tree or grid row's speed over the matching BVH row's (NAN on the BVH's rows
 * and on the refit rows). */
static void table_add(Table *t, const char *name, const char *rt, const char *em, double ratio,
                      double vs_bvh) {
    if (t->n >= (int)(sizeof t->rows / sizeof t->rows[0])) die("table full");
    Row *r = &t->rows[t->n++];
    snprintf(r->name, sizeof r->name, "%s", name);
    snprintf(r->rt, sizeof r->rt, "%s", rt);
    snprintf(r->em, sizeof r->em, "%s", em);
    fmt_ratio(r->ratio, sizeof r->ratio, ratio);
    fmt_ratio(r->vs_bvh, sizeof r->vs_bvh, vs_bvh);
}

/* Time rows: ms; ratio = Embree time / rtanim time (so > 1 means rtanim faster). */
static void add_time_row(Table *t, const char *name, double rt_s, double em_s, double vs_bvh) {
    char a[48], b[48];
    snprintf(a, sizeof a, "%.2f ms", rt_s * 1e3);
    snprintf(b, sizeof b, "%.2f ms", em_s * 1e3);
    table_add(t, name, a, b, em_s / rt_s, vs_bvh);
}

/* Ray rows: Mrays/s; ratio = rtanim rate / Embree rate. */
static void add_rate_row(Table *t, const char *name, size_t nrays, double rt_s, double em_s,
                         double vs_bvh) {
    char a[48], b[48];
    double ra = (double)nrays / rt_s * 1e-6, rb = (double)nrays / em_s * 1e-6;
    snprintf(a, sizeof a, "%.2f Mrays/s", ra);
    snprintf(b, sizeof b, "%.2f Mrays/s", rb);
    table_add(t, name, a, b, ra / rb, vs_bvh);
}

static void table_print(const Table *t) {
    printf("| measurement | rtanim median | Embree median | ratio (rtanim speed / Embree speed) "
           "| speed / BVH speed (kd-tree and grid rows) |\n");
    printf("| --- | ---: | ---: | ---: | ---: |\n");
    for (int i = 0; i < t->n; i++)
        printf("| %s | %s | %s | %s | %s |\n", t->rows[i].name, t->rows[i].rt, t->rows[i].em,
               t->rows[i].ratio, t->rows[i].vs_bvh);
}

/* Hit-count agreement lines, printed after the timing table of a scene. */
typedef struct {
    char lines[64][320];
    int n;
} Agree;


/* --verbose: the first few disagreeing rays, with a double-precision brute-force answer. */
static int g_verbose;
static const float *g_bf_v;
static const uint32_t *g_bf_idx;
static uint32_t g_bf_nt;

/* Moller-Trumbore in double; returns t or INFINITY. */
static double tri_t(const RtaRay *r, uint32_t prim) {
    const float *a = g_bf_v + 3 * (size_t)g_bf_idx[3 * (size_t)prim];
    const float *b = g_bf_v + 3 * (size_t)g_bf_idx[3 * (size_t)prim + 1];
    const float *c = g_bf_v + 3 * (size_t)g_bf_idx[3 * (size_t)prim + 2];
    double e1[3] = {(double)b[0] - a[0], (double)b[1] - a[1], (double)b[2] - a[2]};
    double e2[3] = {(double)c[0] - a[0], (double)c[1] - a[1], (double)c[2] - a[2]};
    double d[3] = {r->dir_x, r->dir_y, r->dir_z};
    double pv[3] = {d[1] * e2[2] - d[2] * e2[1], d[2] * e2[0] - d[0] * e2[2],
                    d[0] * e2[1] - d[1] * e2[0]};
    double det = e1[0] * pv[0] + e1[1] * pv[1] + e1[2] * pv[2];
    if (det == 0.0) return INFINITY;
    double inv = 1.0 / det;
    double tv[3] = {(double)r->org_x - a[0], (double)r->org_y - a[1], (double)r->org_z - a[2]};
    double u = (tv[0] * pv[0] + tv[1] * pv[1] + tv[2] * pv[2]) * inv;
    if (u < 0.0 || u > 1.0) return INFINITY;
    double qv[3] = {tv[1] * e1[2] - tv[2] * e1[1], tv[2] * e1[0] - tv[0] * e1[2],
                    tv[0] * e1[1] - tv[1] * e1[0]};
    double v = (d[0] * qv[0] + d[1] * qv[1] + d[2] * qv[2]) * inv;
    if (v < 0.0 || u + v > 1.0) return INFINITY;
    double t = (e2[0] * qv[0] + e2[1] * qv[1] + e2[2] * qv[2]) * inv;
    return t;
}

/* Closest t in (tnear, tfar) over all triangles, and its prim (UINT32_MAX if none). */
static double brute(const RtaRay *r, uint32_t *prim) {
    double best = INFINITY;
    *prim = UINT32_MAX;
    for (uint32_t i = 0; i < g_bf_nt; i++) {
        double t = tri_t(r, i);
        if (t > r->tnear && t < r->tfar && t < best) { best = t; *prim = i; }
    }
    return best;
}

static void verbose_ray(const char *what, size_t i, const RtaRay *r, uint32_t pa, float ta,
                        uint32_t pb, float tb) {
    uint32_t bp;
    double bt = brute(r, &bp);
    fprintf(stderr,
            "  [%s] ray %zu org (%.9g %.9g %.9g) dir (%.9g %.9g %.9g) tnear %.9g tfar %.9g\n"
            "      rtanim prim %d t %.9g | Embree prim %d t %.9g | double brute force prim %d t "
            "%.12g; double t of rtanim prim %.12g, of Embree prim %.12g\n",
            what, i, r->org_x, r->org_y, r->org_z, r->dir_x, r->dir_y, r->dir_z, r->tnear,
            r->tfar, (int)pa, ta, (int)pb, tb, (int)bp, bt,
            pa == UINT32_MAX ? (double)INFINITY : tri_t(r, pa),
            pb == UINT32_MAX ? (double)INFINITY : tri_t(r, pb));
}

/* Does an engine's answer (prim UINT32_MAX: miss) match the double-precision brute force? */
static int matches_bf(uint32_t prim, float t, uint32_t bf_prim, double bf_t) {
    if (bf_prim == UINT32_MAX) return prim == UINT32_MAX;
    if (prim == UINT32_MAX) return 0;
    return fabs((double)t - bf_t) <= 1e-5 * fmax(fabs(bf_t), 1e-6);
}

/* Rays per row for which a disagreement is settled by brute force (the rest count as
 * unchecked); brute force over 2M triangles takes about 10 ms a ray. */
#define BF_CAP 200

/* Returns the share of rays with the same answer in both (hit/miss and triangle; a tie on a
 * shared edge counts as a difference). */
static double agree_hits(Agree *a, const char *what, const Result *rt, const Result *em,
                         const RaySet *rs) {
    size_t n = rs->n, shown = 0, shown_hm = 0, checked = 0;
    size_t hr = 0, he = 0, hitmiss = 0, prim = 0;
    size_t both_ok = 0, only_rt = 0, only_em = 0, neither = 0;
    double max_rel = 0.0;
    for (size_t i = 0; i < n; i++) {
        int a1 = rt->prim[i] != UINT32_MAX, b1 = em->prim[i] != UINT32_MAX;
        hr += (size_t)a1;
        he += (size_t)b1;
        if (a1 != b1 || (a1 && rt->prim[i] != em->prim[i])) {
            if (a1 != b1) hitmiss++;
            else prim++;
            /* all hit/miss differences (up to 8), and the first 8 prim differences */
            if (g_verbose && ((a1 != b1 && shown_hm < 8) || (a1 == b1 && shown < 8))) {
                verbose_ray(what, i, &rs->r[i], rt->prim[i], rt->t[i], em->prim[i], em->t[i]);
                if (a1 != b1) shown_hm++;
                else shown++;
            }
            if (checked < BF_CAP) {
                checked++;
                uint32_t bp;
                double bt = brute(&rs->r[i], &bp);
                int ro = matches_bf(rt->prim[i], rt->t[i], bp, bt);
                int eo = matches_bf(em->prim[i], em->t[i], bp, bt);
                both_ok += (size_t)(ro && eo);
                only_rt += (size_t)(ro && !eo);
                only_em += (size_t)(!ro && eo);
                neither += (size_t)(!ro && !eo);
            }
            continue;
        }
        if (!a1) continue;
        double rel = fabs((double)rt->t[i] - (double)em->t[i]) /
                     fmax(fabs((double)em->t[i]), 1e-30);
        if (rel > max_rel) max_rel = rel;
    }
    double same = n ? (double)(n - hitmiss - prim) / (double)n : 1.0;
    if (a->n >= 64) return same;
    size_t unchecked = hitmiss + prim - checked;
    char extra[48] = "";
    if (unchecked) snprintf(extra, sizeof extra, " (+%zu unchecked)", unchecked);
    snprintf(a->lines[a->n++], sizeof a->lines[0],
             "| %s | %zu | %zu | %zu | %zu | %zu | %.3f%% | %zu / %zu / %zu / %zu%s | %.1e |",
             what, n, hr, he, hitmiss, prim, 100.0 * same, both_ok, only_rt, only_em, neither,
             extra, max_rel);
    return same;
}

/* Returns the share of rays both call occluded or both call free. */
static double agree_occ(Agree *a, const char *what, const Result *rt, const Result *em,
                        const RaySet *rs) {
    size_t n = rs->n, shown = 0, checked = 0;
    size_t hr = 0, he = 0, diff = 0;
    size_t only_rt = 0, only_em = 0;
    for (size_t i = 0; i < n; i++) {
        int x = rt->occ[i] != 0, y = em->occ[i] != 0;
        hr += (size_t)x;
        he += (size_t)y;
        if (x == y) continue;
        diff++;
        if (g_verbose && shown < 8) {
            verbose_ray(what, i, &rs->r[i], x ? 0 : UINT32_MAX, NAN, y ? 0 : UINT32_MAX, NAN);
            shown++;
        }
        if (checked < BF_CAP) {
            checked++;
            uint32_t bp;
            (void)brute(&rs->r[i], &bp);
            int bo = bp != UINT32_MAX;
            only_rt += (size_t)(x == bo);
            only_em += (size_t)(y == bo);
        }
    }
    double same = n ? (double)(n - diff) / (double)n : 1.0;
    if (a->n >= 64) return same;
    char extra[48] = "";
    if (diff > checked) snprintf(extra, sizeof extra, " (+%zu unchecked)", diff - checked);
    snprintf(a->lines[a->n++], sizeof a->lines[0],
             "| %s | %zu | %zu | %zu | %zu | - | %.3f%% | 0 / %zu / %zu / 0%s | - |", what, n, hr,
             he, diff, 100.0 * same, only_rt, only_em, extra);
    return same;
}

static void agree_print(const Agree *a) {
    printf("| rays (rtanim call vs Embree call) | rays | rtanim hits (occluded) | Embree hits "
           "(occluded) | hit/miss differs | prim differs | same answer | differing rays vs "
           "double-precision brute force: both right / only rtanim / only Embree / neither | "
           "max rel. t diff, same prim |\n");
    printf("| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |\n");
    for (int i = 0; i < a->n; i++) printf("%s\n", a->lines[i]);
}

/* The rows of one non-BVH engine (kd-tree or grid) against Embree (the share of equal answers,
 * from agree_hits/agree_occ) and against the BVH rows on the same rays: the rtanim engines share
 * their triangle kernel, so any difference there points at a traversal, not at rounding. */
typedef struct {
    const char *engine;  /* "kd-tree", "grid" */
    char lines[24][320];
    int n;
    double min_same;  /* lowest share of equal answers with Embree over the engine's rows */
} OtherAgree;

static void other_agree(OtherAgree *k, const char *what, const Result *kd, const Result *bvh,
                        const RaySet *rs, int occlusion, double same_em) {
    if (same_em < k->min_same) k->min_same = same_em;
    if (k->n >= (int)(sizeof k->lines / sizeof k->lines[0])) return;
    char *line = k->lines[k->n++];
    if (!bvh) {
        snprintf(line, sizeof k->lines[0], "| %s | %zu | %.3f%% | - | - | - |", what, rs->n,
                 100.0 * same_em);
        return;
    }
    size_t hitmiss = 0, prim = 0, tdiff = 0;
    double max_rel = 0.0;
    for (size_t i = 0; i < rs->n; i++) {
        if (occlusion) {
            hitmiss += (size_t)((kd->occ[i] != 0) != (bvh->occ[i] != 0));
            continue;
        }
        int a = kd->prim[i] != UINT32_MAX, b = bvh->prim[i] != UINT32_MAX;
        if (a != b) hitmiss++;
        else if (a && kd->prim[i] != bvh->prim[i]) prim++;
        else if (a && kd->t[i] != bvh->t[i]) {
            tdiff++;
            double rel = fabs((double)kd->t[i] - (double)bvh->t[i]) /
                         fmax(fabs((double)bvh->t[i]), 1e-30);
            if (rel > max_rel) max_rel = rel;
        }
    }
    if (occlusion)
        snprintf(line, sizeof k->lines[0], "| %s | %zu | %.3f%% | %zu | - | - |", what, rs->n,
                 100.0 * same_em, hitmiss);
    else
        snprintf(line, sizeof k->lines[0], "| %s | %zu | %.3f%% | %zu | %zu | %zu (%.1e) |", what,
                 rs->n, 100.0 * same_em, hitmiss, prim, tdiff, max_rel);
}

static void other_agree_print(const OtherAgree *k) {
    printf("| %s rays | rays | same answer as Embree | hit/miss (occluded) differs from "
           "the BVH row | prim differs from the BVH row | same prim, t differs from the BVH row "
           "(max rel.) |\n",
           k->engine);
    printf("| --- | ---: | ---: | ---: | ---: | ---: |\n");
    for (int i = 0; i < k->n; i++) printf("%s\n", k->lines[i]);
}

/* ------------------------------------------------------------------------------------------ */
/* Options                                                                                    */

/* The rtanim engines: the BVH, which the "speed / BVH speed" column divides by, then the other
 * engines, each with the same rows as the BVH and an agreement table of its own. */
enum { ENG_BVH, ENG_KD, ENG_GRID, ENG_COUNT };
static const char *const ENG_KEY[ENG_COUNT] = {"bvh", "kd", "grid"};   /* --accel */
static const char *const ENG_NAME[ENG_COUNT] = {"BVH", "kd-tree", "grid"}; /* row labels */
static const RtaAccel ENG_ACCEL[ENG_COUNT] = {RTA_ACCEL_BVH, RTA_ACCEL_KDTREE, RTA_ACCEL_GRID};
/* The issue whose agreement target (at least 99.95% of rays) each non-BVH engine is held to. */
static const int ENG_ISSUE[ENG_COUNT] = {0, 12, 13};

/* The grid once more without each of its traversal options, on the primary rta_trace and 16x16
 * packet rows only (rta_object_set_grid_options with the default density). */
#define GRID_VARIANTS 2
static const char *const GRID_VARIANT_NAME[GRID_VARIANTS] = {"grid without macrocells",
                                                             "grid without mailboxing"};
static const RtaGridFlags GRID_VARIANT_FLAGS[GRID_VARIANTS] = {RTA_GRID_MAILBOX,
                                                               RTA_GRID_MACROCELLS};

typedef struct {
    int runs;
    int size;
    int copies;
    int robust;
    int quick;
    int accel[ENG_COUNT];  /* which rtanim engines get rows (--accel), by ENG_* */
    const char *scenes;
    const char *only;
    const char *ppm;
} Opts;

static int want(const Opts *o, const char *key) {
    if (!o->only) return 1;
    char buf[256];
    snprintf(buf, sizeof buf, "%s", o->only);
    for (char *save = NULL, *t = strtok_r(buf, ",", &save); t; t = strtok_r(NULL, ",", &save))
        if (strcmp(t, key) == 0) return 1;
    return 0;
}

static const char *build_name(RtaBuild b) {
    static const char *bvh[] = {"DEFAULT", "SWEEP_SAH", "BINNED_SAH", "SPATIAL_MEDIAN",
                                "MORTON"};
    if (b < sizeof bvh / sizeof bvh[0]) return bvh[b];
    if (b == RTA_BUILD_KD_EXACT_SAH) return "KD_EXACT_SAH";
    if (b == RTA_BUILD_KD_BINNED_SAH) return "KD_BINNED_SAH";
    if (b == RTA_BUILD_GRID_BOUNDS) return "GRID_BOUNDS";
    if (b == RTA_BUILD_GRID_OVERLAP) return "GRID_OVERLAP";
    return "?";
}
static const char *QUALITY_NAMES[] = {"LOW", "MEDIUM", "HIGH", "REFIT"};

/* ------------------------------------------------------------------------------------------ */
/* Embree scene helpers                                                                       */

/* A scene with one triangle geometry over the mesh's own arrays (shared buffers: the vertex
 * array carries the 16-byte tail padding Embree requires). Not committed. */
static RTCScene em_scene_shared(RTCDevice dev, const Mesh *m, enum RTCBuildQuality q,
                                enum RTCSceneFlags flags) {
    RTCScene s = rtcNewScene(dev);
    rtcSetSceneFlags(s, flags);
    rtcSetSceneBuildQuality(s, q);
    RTCGeometry g = rtcNewGeometry(dev, RTC_GEOMETRY_TYPE_TRIANGLE);
    rtcSetGeometryBuildQuality(g, q);
    rtcSetSharedGeometryBuffer(g, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, m->v, 0,
                               3 * sizeof(float), m->nv);
    rtcSetSharedGeometryBuffer(g, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, m->idx, 0,
                               3 * sizeof(uint32_t), m->nt);
    rtcCommitGeometry(g);
    rtcAttachGeometry(s, g);
    rtcReleaseGeometry(g);
    return s;
}


/* Grey image of the primary hits (|cos| between the ray and the triangle normal). */
static void write_ppm(const char *dir, const Mesh *m, const RaySet *prim, const Result *res,
                      int w) {
    char path[4096], base[64];
    snprintf(base, sizeof base, "%s", m->name);
    for (char *c = base; *c; c++)
        if (*c == ' ' || *c == '(' || *c == ')' || *c == '.') *c = '_';
    snprintf(path, sizeof path, "%s/%s.ppm", dir, base);
    FILE *f = fopen(path, "wb");
    if (!f) die("cannot write %s: %s", path, strerror(errno));
    fprintf(f, "P6\n%d %d\n255\n", w, w);
    for (size_t i = 0; i < (size_t)w * w; i++) {
        unsigned char px[3] = {30, 30, 60};
        uint32_t pid = res->prim[i];
        if (pid != UINT32_MAX) {
            const float *a = m->v + 3 * (size_t)m->idx[3 * (size_t)pid];
            const float *b = m->v + 3 * (size_t)m->idx[3 * (size_t)pid + 1];
            const float *c = m->v + 3 * (size_t)m->idx[3 * (size_t)pid + 2];
            V3 n = vnorm(vcross(v3(b[0] - a[0], b[1] - a[1], b[2] - a[2]),
                                v3(c[0] - a[0], c[1] - a[1], c[2] - a[2])));
            const RtaRay *r = &prim->r[i];
            float g = fabsf(vdot(n, v3(r->dir_x, r->dir_y, r->dir_z)));
            px[0] = px[1] = px[2] = (unsigned char)(40.0f + 215.0f * g);
        }
        fwrite(px, 1, 3, f);
    }
    fclose(f);
    note("wrote %s", path);
}

/* `grid_flags`: RTA_GRID_* for a grid object (set with the default density before the build),
 * or -1 to leave the object's defaults. */
static RtaObjectId rt_add_mesh(RtaContext *ctx, const Mesh *m, RtaAccel accel, RtaMotion motion,
                               RtaBuild b, long grid_flags) {
    RtaObjectId id;
    g_rta_err_ctx = ctx;
    RTA_CHECK(rta_begin_object(ctx, accel, motion, &id));
    RTA_CHECK(rta_object_set_build(ctx, id, b));
    if (grid_flags >= 0)
        RTA_CHECK(rta_object_set_grid_options(ctx, id, 0.0f, (RtaGridFlags)grid_flags));
    RTA_CHECK(rta_push_triangles(ctx, m->v, m->nv, m->idx, m->nt));
    RTA_CHECK(rta_end_object(ctx));
    return id;
}

/* ------------------------------------------------------------------------------------------ */
/* One scene                                                                                  */

typedef struct {
    const char *label;  /* row label */
    TraceFn rt_fn;
    int rt_chunk;
    const uint32_t *rt_order;
    TraceFn em_fn;
    const uint32_t *em_order;
    int occlusion;
    int em_shared_with_prev;  /* reuse the previous pair's Embree times and results */
} Pair;

/* "primary: rta_trace ..." -> "primary, <engine>: rta_trace ..." */
static void engine_label(char *out, size_t n, const char *label, const char *engine) {
    const char *colon = strstr(label, ": ");
    if (!colon) {
        snprintf(out, n, "%s, %s", label, engine);
        return;
    }
    snprintf(out, n, "%.*s, %s%s", (int)(colon - label), label, engine, colon);
}

/* One non-BVH rtanim context whose rows run_pairs adds beside the BVH's. */
#define MAX_SLOTS 8
typedef struct {
    const char *name;   /* the engine in row labels: "kd-tree", "grid", "grid without macrocells" */
    RtaContext *ctx;
    unsigned pairs;     /* bit p set: the slot traces pair p (~0u: every pair) */
    OtherAgree *agree;  /* the agreement table of its engine */
    double med[16];     /* out: median time per pair (NAN where the slot does not trace) */
} Slot;

/* Runs the pairs `runs` times and adds rows and agreement lines. Per repetition and pair the
 * engines take turns (BVH, Embree, then each slot in order), so a load spike hits all; every
 * rtanim row of a pair reuses the very Embree measurement the BVH row is compared with. `bvh`
 * may be NULL (its rows are left out, and the other rows' BVH ratios and comparisons with it). */
static void run_pairs(Engines *e, RtaContext *bvh, Slot *slots, int ns, const RaySet *rs,
                      Pair *pairs, int np, int runs, Table *tab, Agree *ag, Result *em_keep) {
    double rt_t[16][64], em_t[16][64], sl_t[MAX_SLOTS][16][64];
    Result rt_res[16], em_res[16], sl_res[MAX_SLOTS][16];
    if (np > 16 || ns > MAX_SLOTS) die("run_pairs: too many pairs or slots");
    memset(rt_res, 0, sizeof rt_res);
    memset(em_res, 0, sizeof em_res);
    memset(sl_res, 0, sizeof sl_res);
    /* results only where a pair is traced (a shared Embree measurement keeps the previous
     * pair's results) */
    for (int p = 0; p < np; p++) {
        if (bvh) rt_res[p] = result_new(rs->n);
        if (!(pairs[p].em_shared_with_prev && p > 0)) em_res[p] = result_new(rs->n);
        for (int s = 0; s < ns; s++)
            if (slots[s].pairs >> p & 1u) sl_res[s][p] = result_new(rs->n);
    }
    for (int r = 0; r < runs; r++) {
        for (int p = 0; p < np; p++) {
            const Pair *q = &pairs[p];
            if (bvh) {
                e->rt = bvh;
                g_rta_err_ctx = bvh;
                rt_t[p][r] = q->rt_fn(e, rs, q->rt_order, q->rt_chunk, &rt_res[p]);
            }
            if (q->em_shared_with_prev && p > 0) {
                em_t[p][r] = em_t[p - 1][r];
            } else {
                em_t[p][r] = q->em_fn(e, rs, q->em_order, 16, &em_res[p]);
            }
            for (int s = 0; s < ns; s++) {
                if (!(slots[s].pairs >> p & 1u)) continue;
                e->rt = slots[s].ctx;
                g_rta_err_ctx = slots[s].ctx;
                sl_t[s][p][r] = q->rt_fn(e, rs, q->rt_order, q->rt_chunk, &sl_res[s][p]);
            }
        }
    }
    for (int p = 0; p < np; p++) {
        const Result *emr = &em_res[p];
        for (int q = p; q > 0 && pairs[q].em_shared_with_prev; q--) emr = &em_res[q - 1];
        double em_med = median(em_t[p], runs);
        double bvh_med = bvh ? median(rt_t[p], runs) : NAN;
        char what[200];
        if (bvh) {
            engine_label(what, sizeof what, pairs[p].label, ENG_NAME[ENG_BVH]);
            add_rate_row(tab, what, rs->n, bvh_med, em_med, NAN);
            if (pairs[p].occlusion) agree_occ(ag, what, &rt_res[p], emr, rs);
            else agree_hits(ag, what, &rt_res[p], emr, rs);
        }
        for (int s = 0; s < ns; s++) {
            Slot *sl = &slots[s];
            sl->med[p] = NAN;
            if (!(sl->pairs >> p & 1u)) continue;
            const Result *res = &sl_res[s][p];
            sl->med[p] = median(sl_t[s][p], runs);
            engine_label(what, sizeof what, pairs[p].label, sl->name);
            add_rate_row(tab, what, rs->n, sl->med[p], em_med, bvh_med / sl->med[p]);
            double same = pairs[p].occlusion ? agree_occ(ag, what, res, emr, rs)
                                             : agree_hits(ag, what, res, emr, rs);
            other_agree(sl->agree, what, res, bvh ? &rt_res[p] : NULL, rs, pairs[p].occlusion,
                        same);
        }
    }
    if (em_keep) {
        memcpy(em_keep->prim, em_res[0].prim, rs->n * sizeof(uint32_t));
        memcpy(em_keep->t, em_res[0].t, rs->n * sizeof(float));
    }
    for (int p = 0; p < np; p++) {
        result_free(&rt_res[p]);
        result_free(&em_res[p]);
        for (int s = 0; s < ns; s++) result_free(&sl_res[s][p]);
    }
}

static void rt_stats(RtaContext *ctx, RtaObjectId id, RtaObjectStats *st) {
    g_rta_err_ctx = ctx;
    RTA_CHECK(rta_object_stats(ctx, id, st));
}

static void bench_scene(const Mesh *m, RTCDevice dev, const Opts *o) {
    const int runs = o->runs, W = o->size;
    const size_t npix = (size_t)W * W;
    Table tab;
    Agree ag;
    OtherAgree oa[ENG_COUNT]; /* by ENG_*; the BVH's stays unused */
    memset(&tab, 0, sizeof tab);
    memset(&ag, 0, sizeof ag);
    memset(oa, 0, sizeof oa);
    for (int g = 0; g < ENG_COUNT; g++) {
        oa[g].engine = ENG_NAME[g];
        oa[g].min_same = 1.0;
    }
    const enum RTCSceneFlags base_flags = o->robust ? RTC_SCENE_FLAG_ROBUST : RTC_SCENE_FLAG_NONE;
    char label[200];

    note("%s: %u triangles, %u vertices", m->name, m->nt, m->nv);
    g_bf_v = m->v;
    g_bf_idx = m->idx;
    g_bf_nt = m->nt;

    /* 1. Builds ------------------------------------------------------------------------ */
    RtaContext *bctx = rta_context_new(2);
    if (!bctx) die("rta_context_new: %s", rta_last_error(NULL));
    /* The BVH's builders, then the kd-tree's (exact SAH, binned SAH), then the grid's (by
     * triangle bounds, by triangle-cell overlap; the default density). */
#define NBUILDS 8
    static const RtaBuild builds[NBUILDS] = {
        RTA_BUILD_SWEEP_SAH,    RTA_BUILD_BINNED_SAH,    RTA_BUILD_SPATIAL_MEDIAN,
        RTA_BUILD_MORTON,       RTA_BUILD_KD_EXACT_SAH,  RTA_BUILD_KD_BINNED_SAH,
        RTA_BUILD_GRID_BOUNDS,  RTA_BUILD_GRID_OVERLAP};
    static const int build_eng[NBUILDS] = {ENG_BVH, ENG_BVH, ENG_BVH,  ENG_BVH,
                                           ENG_KD,  ENG_KD,  ENG_GRID, ENG_GRID};
    static const enum RTCBuildQuality qual[3] = {RTC_BUILD_QUALITY_LOW, RTC_BUILD_QUALITY_MEDIUM,
                                                 RTC_BUILD_QUALITY_HIGH};
    /* rtanim builder -> the Embree quality it is compared with (closest in kind: the exact kd
     * SAH with perfect splits ~ HIGH, Embree's SAH with spatial splits; the grid's fastest
     * build ~ LOW, its slower, tighter one ~ MEDIUM). */
    static const int pair_q[NBUILDS] = {2, 1, 0, 0, 2, 1, 0, 1};
    const int bin_bvh = 1; /* the other engines' "speed / BVH speed" is to the binned BVH build */
    int use_b[NBUILDS];
    for (int b = 0; b < NBUILDS; b++) use_b[b] = o->accel[build_eng[b]];
    double bt[NBUILDS][64], qt[3][64], lib_ms[NBUILDS][64];
    RtaObjectStats bst[NBUILDS];
    memset(bst, 0, sizeof bst);
    note("%s: builds (%d runs)", m->name, runs);
    for (int r = 0; r < runs; r++) {
        for (int b = 0; b < NBUILDS; b++) {
            if (!use_b[b]) continue;
            double t0 = now_s();
            RtaObjectId id = rt_add_mesh(bctx, m, ENG_ACCEL[build_eng[b]], RTA_MOTION_STATIC,
                                         builds[b], -1);
            bt[b][r] = now_s() - t0;
            rt_stats(bctx, id, &bst[b]);
            lib_ms[b][r] = bst[b].last_update_ms;
            RTA_CHECK(rta_delete_object(bctx, id));
            RTA_CHECK(rta_end_frame(bctx));
        }
        for (int q = 0; q < 3; q++) {
            RTCScene s = em_scene_shared(dev, m, qual[q], base_flags);
            double t0 = now_s();
            rtcCommitScene(s);
            qt[q][r] = now_s() - t0;
            rtcReleaseScene(s);
        }
    }
    rta_context_free(bctx);
    for (int b = 0; b < NBUILDS; b++) {
        if (!use_b[b]) continue;
        int other = build_eng[b] != ENG_BVH;
        snprintf(label, sizeof label, "build: rtanim %s%s%s vs Embree %s",
                 other ? ENG_NAME[build_eng[b]] : "", other ? " " : "", build_name(builds[b]),
                 QUALITY_NAMES[pair_q[b]]);
        double vs_bvh = other && o->accel[ENG_BVH]
                            ? median(bt[bin_bvh], runs) / median(bt[b], runs)
                            : NAN;
        add_time_row(&tab, label, median(bt[b], runs), median(qt[pair_q[b]], runs), vs_bvh);
    }

    /* 2. Tracing setup: each rtanim engine's default builder (BVH: binned SAH; kd-tree: exact
     * SAH and grid: triangle-cell overlap, for static objects) vs Embree MEDIUM (its default);
     * then the grid without macrocells and without mailboxing. ------------------------------ */
    Engines e;
    memset(&e, 0, sizeof e);
    /* by ENG_*, then the grid variants */
    RtaContext *tctx[ENG_COUNT + GRID_VARIANTS];
    RtaObjectStats tst[ENG_COUNT + GRID_VARIANTS];
    memset(tctx, 0, sizeof tctx);
    memset(tst, 0, sizeof tst);
    for (int k = 0; k < ENG_COUNT + GRID_VARIANTS; k++) {
        int eng = k < ENG_COUNT ? k : ENG_GRID;
        if (!o->accel[eng]) continue;
        tctx[k] = rta_context_new(2);
        if (!tctx[k]) die("rta_context_new: %s", rta_last_error(NULL));
        g_rta_err_ctx = tctx[k];
        RtaObjectId tid =
            rt_add_mesh(tctx[k], m, ENG_ACCEL[eng], RTA_MOTION_STATIC, RTA_BUILD_DEFAULT,
                        k < ENG_COUNT ? -1 : (long)GRID_VARIANT_FLAGS[k - ENG_COUNT]);
        RtaInstanceId tinst;
        RTA_CHECK(rta_load_identity(tctx[k]));
        RTA_CHECK(rta_instantiate(tctx[k], tid, &tinst));
        RTA_CHECK(rta_end_frame(tctx[k]));
        rt_stats(tctx[k], tid, &tst[k]);
    }
    /* The rows beside the BVH's: the other engines (every pair), then the grid variants (the
     * primary pairs 0 and 3 only; they come last, so the secondary rays take the first
     * `nfull`). */
    Slot slots[MAX_SLOTS];
    int nslots = 0, nfull = 0;
    memset(slots, 0, sizeof slots);
    for (int k = 0; k < ENG_COUNT + GRID_VARIANTS; k++) {
        if (k == ENG_BVH || !tctx[k]) continue;
        Slot *sl = &slots[nslots++];
        sl->name = k < ENG_COUNT ? ENG_NAME[k] : GRID_VARIANT_NAME[k - ENG_COUNT];
        sl->ctx = tctx[k];
        sl->pairs = k < ENG_COUNT ? ~0u : (1u << 0) | (1u << 3);
        sl->agree = &oa[k < ENG_COUNT ? k : ENG_GRID];
        if (k < ENG_COUNT) nfull = nslots;
    }
    e.em = em_scene_shared(dev, m, RTC_BUILD_QUALITY_MEDIUM, base_flags);
    rtcCommitScene(e.em);
    e.hits = xmalloc(npix * sizeof(RtaHit));
    e.pkt = xmalloc(sizeof(RtaPacket));
    e.pkt_hit = xmalloc(sizeof(RtaPacketHit));
    e.rh16 = xaligned(64, sizeof(struct RTCRayHit16));
    e.r16 = xaligned(64, sizeof(struct RTCRay16));
    e.valid16 = xaligned(64, 16 * sizeof(int));

    /* Camera: looks at the box centre from the front, well above and to the right; the bounding
     * sphere fills most of the 40-degree field of view. */
    V3 center = vmul(vadd(m->lo, m->hi), 0.5f);
    float radius = 0.5f * vlen(vsub(m->hi, m->lo));
    V3 fwd_dir = vnorm(v3(-0.3f, -0.8f, -1.0f));
    float half = 20.0f * 3.14159265f / 180.0f;
    V3 eye = vsub(center, vmul(fwd_dir, radius / sinf(half) * 0.72f));
    V3 right = vnorm(vcross(fwd_dir, v3(0, 1, 0)));
    V3 up = vcross(right, fwd_dir);
    float th = tanf(half);
    RaySet prim;
    prim.n = npix;
    prim.common_origin = 1;
    prim.r = xmalloc(npix * sizeof(RtaRay));
    for (int y = 0; y < W; y++)
        for (int x = 0; x < W; x++) {
            float sx = (2.0f * ((float)x + 0.5f) / (float)W - 1.0f) * th;
            float sy = (1.0f - 2.0f * ((float)y + 0.5f) / (float)W) * th;
            V3 d = vnorm(vadd(fwd_dir, vadd(vmul(right, sx), vmul(up, sy))));
            RtaRay *r = &prim.r[(size_t)y * W + x];
            r->org_x = eye.x; r->org_y = eye.y; r->org_z = eye.z; r->tnear = 0.0f;
            r->dir_x = d.x; r->dir_y = d.y; r->dir_z = d.z; r->tfar = INFINITY;
        }
    uint32_t *ord_row = identity_order(npix);
    uint32_t *ord4 = tile_order(W, 4), *ord8 = tile_order(W, 8), *ord16 = tile_order(W, 16);

    /* 3. Primary rays --------------------------------------------------------------------- */
    note("%s: primary rays", m->name);
    Result prim_em = result_new(npix);
    Pair pp[4] = {
        {"primary: rta_trace (rows of 1024) vs rtcIntersect1 (same order)", rt_trace1, W,
         ord_row, em_intersect1, ord_row, 0, 0},
        {"primary: rta_trace COHERENT (16 rows per call) vs rtcIntersect1", rt_trace_coh,
         16 * W, ord_row, em_intersect1, ord_row, 0, 1},
        {"primary: rta_trace_packet 8x8 tiles vs rtcIntersect16 4x4 tiles", rt_trace_pkt, 64,
         ord8, em_intersect16, ord4, 0, 0},
        {"primary: rta_trace_packet 16x16 tiles vs rtcIntersect16 4x4 tiles", rt_trace_pkt, 256,
         ord16, em_intersect16, ord4, 0, 1},
    };
    if (W != 1024) {
        static char lbl0[120];
        snprintf(lbl0, sizeof lbl0, "primary: rta_trace (rows of %d) vs rtcIntersect1 (same order)",
                 W);
        pp[0].label = lbl0;
    }
    run_pairs(&e, tctx[ENG_BVH], slots, nslots, &prim, pp, 4, runs, &tab, &ag, &prim_em);
    /* What the grid's traversal options are worth: the full grid's speed over each variant's,
     * on primary rta_trace rows and 16x16 packets (read before the secondary rays reuse the
     * slots' medians). */
    double grid_gain[GRID_VARIANTS][2];
    for (int v = 0; v < GRID_VARIANTS; v++) grid_gain[v][0] = grid_gain[v][1] = NAN;
    {
        const Slot *full = NULL;
        for (int s = 0; s < nslots; s++)
            if (slots[s].ctx == tctx[ENG_GRID]) full = &slots[s];
        for (int s = 0; full && s < nslots; s++)
            for (int v = 0; v < GRID_VARIANTS; v++)
                if (slots[s].ctx == tctx[ENG_COUNT + v]) {
                    grid_gain[v][0] = slots[s].med[0] / full->med[0];
                    grid_gain[v][1] = slots[s].med[3] / full->med[3];
                }
    }

    /* Secondary rays: one per pixel whose primary ray hit (Embree's rtcIntersect1 answer),
     * in Morton order of the pixels so consecutive rays stay close; same arrays for both. */
    size_t nsec = 0;
    for (size_t i = 0; i < npix; i++) nsec += prim_em.prim[i] != UINT32_MAX;
    RaySet shadow, diffuse;
    shadow.n = diffuse.n = nsec;
    shadow.common_origin = diffuse.common_origin = 0;
    shadow.r = xmalloc((nsec ? nsec : 1) * sizeof(RtaRay));
    diffuse.r = xmalloc((nsec ? nsec : 1) * sizeof(RtaRay));
    V3 light = vadd(center, vmul(vnorm(v3(-0.6f, 1.0f, 0.5f)), 3.0f * radius));
    float eps = 1e-4f * radius;
    uint64_t seed = 0x5EEDB0B5ull;
    size_t k = 0;
    uint32_t side = 1;
    while (side < (uint32_t)W) side <<= 1;
    for (uint32_t code = 0; code < side * side; code++) {
        uint32_t x, y;
        morton_decode(code, &x, &y);
        if (x >= (uint32_t)W || y >= (uint32_t)W) continue;
        size_t i = (size_t)y * W + x;
        uint32_t pid = prim_em.prim[i];
        if (pid == UINT32_MAX) continue;
        const RtaRay *pr = &prim.r[i];
        V3 d = v3(pr->dir_x, pr->dir_y, pr->dir_z);
        V3 p = vadd(v3(pr->org_x, pr->org_y, pr->org_z), vmul(d, prim_em.t[i]));
        const float *a = m->v + 3 * (size_t)m->idx[3 * (size_t)pid];
        const float *b = m->v + 3 * (size_t)m->idx[3 * (size_t)pid + 1];
        const float *c = m->v + 3 * (size_t)m->idx[3 * (size_t)pid + 2];
        V3 n = vnorm(vcross(v3(b[0] - a[0], b[1] - a[1], b[2] - a[2]),
                            v3(c[0] - a[0], c[1] - a[1], c[2] - a[2])));
        if (vdot(n, d) > 0) n = vmul(n, -1.0f);
        /* shadow ray toward the point light */
        V3 l = vsub(light, p);
        float dist = vlen(l);
        l = vmul(l, 1.0f / dist);
        RtaRay *s = &shadow.r[k];
        s->org_x = p.x; s->org_y = p.y; s->org_z = p.z; s->tnear = eps;
        s->dir_x = l.x; s->dir_y = l.y; s->dir_z = l.z; s->tfar = dist;
        /* cosine-weighted direction in the hemisphere the primary ray came from */
        float u1 = rng_float(&seed), u2 = rng_float(&seed);
        float rr = sqrtf(u1), phi = 2.0f * 3.14159265f * u2;
        V3 t1 = fabsf(n.x) > 0.5f ? v3(0, 1, 0) : v3(1, 0, 0);
        V3 bx = vnorm(vcross(t1, n)), by = vcross(n, bx);
        V3 dd = vnorm(vadd(vadd(vmul(bx, rr * cosf(phi)), vmul(by, rr * sinf(phi))),
                           vmul(n, sqrtf(fmaxf(0.0f, 1.0f - u1)))));
        RtaRay *q = &diffuse.r[k];
        q->org_x = p.x; q->org_y = p.y; q->org_z = p.z; q->tnear = eps;
        q->dir_x = dd.x; q->dir_y = dd.y; q->dir_z = dd.z; q->tfar = INFINITY;
        k++;
    }
    if (o->ppm) write_ppm(o->ppm, m, &prim, &prim_em, W);
    uint32_t *ord_sec = identity_order(nsec ? nsec : 1);
    note("%s: %zu of %zu primary rays hit; %zu shadow and diffuse rays", m->name, nsec, npix,
         nsec);

    if (nsec) {
        note("%s: shadow rays", m->name);
        Pair sp[4] = {
            {"shadow: rta_occluded (1024 per call) vs rtcOccluded1", rt_occluded1, 1024,
             ord_sec, em_occluded1, ord_sec, 1, 0},
            {"shadow: rta_occluded COHERENT (16384 per call) vs rtcOccluded1", rt_occluded_coh,
             16384, ord_sec, em_occluded1, ord_sec, 1, 1},
            {"shadow: rta_occluded_packet 64 vs rtcOccluded16", rt_occluded_pkt, 64, ord_sec,
             em_occluded16, ord_sec, 1, 0},
            {"shadow: rta_occluded_packet 256 vs rtcOccluded16", rt_occluded_pkt, 256, ord_sec,
             em_occluded16, ord_sec, 1, 1},
        };
        run_pairs(&e, tctx[ENG_BVH], slots, nfull, &shadow, sp, 4, runs, &tab, &ag, NULL);
        note("%s: diffuse rays", m->name);
        Pair dp[3] = {
            {"diffuse: rta_trace (1024 per call) vs rtcIntersect1", rt_trace1, 1024, ord_sec,
             em_intersect1, ord_sec, 0, 0},
            {"diffuse: rta_trace_packet 64 vs rtcIntersect16", rt_trace_pkt, 64, ord_sec,
             em_intersect16, ord_sec, 0, 0},
            {"diffuse: rta_trace_packet 256 vs rtcIntersect16", rt_trace_pkt, 256, ord_sec,
             em_intersect16, ord_sec, 0, 1},
        };
        run_pairs(&e, tctx[ENG_BVH], slots, nfull, &diffuse, dp, 3, runs, &tab, &ag, NULL);
    }
    for (int k = 0; k < ENG_COUNT + GRID_VARIANTS; k++)
        if (tctx[k]) rta_context_free(tctx[k]);
    e.rt = NULL;
    rtcReleaseScene(e.em);

    /* 4. Refit (BVH only: kd-trees and grids rebuild instead) ---------------------------- */
    RtaObjectStats rst0, rst1;
    double t_first = NAN;
    memset(&rst0, 0, sizeof rst0);
    memset(&rst1, 0, sizeof rst1);
    float *def[2] = {NULL, NULL};
    if (o->accel[ENG_BVH]) {
        note("%s: refit (%d runs)", m->name, runs);
        for (int i = 0; i < 2; i++) {
            def[i] = xmalloc(3 * (size_t)m->nv * sizeof(float));
            deform(m, 0.9f + 1.3f * (float)i, def[i]);
        }
        RtaContext *rctx = rta_context_new(2);
        if (!rctx) die("rta_context_new: %s", rta_last_error(NULL));
        g_rta_err_ctx = rctx;
        RtaObjectId rid =
            rt_add_mesh(rctx, m, RTA_ACCEL_BVH, RTA_MOTION_DEFORMABLE, RTA_BUILD_DEFAULT, -1);
        RTA_CHECK(rta_object_set_update(rctx, rid, RTA_UPDATE_REFIT));
        RtaInstanceId rinst;
        RTA_CHECK(rta_load_identity(rctx));
        RTA_CHECK(rta_instantiate(rctx, rid, &rinst));
        RTA_CHECK(rta_end_frame(rctx));
        rt_stats(rctx, rid, &rst0);

        /* Embree: LOW scene quality (two-level: the geometry's own quality is honoured), dynamic
         * scene, geometry quality REFIT, vertex buffer owned by Embree (rtcSetNewGeometryBuffer). */
        RTCScene rs = rtcNewScene(dev);
        rtcSetSceneFlags(rs, base_flags | RTC_SCENE_FLAG_DYNAMIC);
        rtcSetSceneBuildQuality(rs, RTC_BUILD_QUALITY_LOW);
        RTCGeometry rg = rtcNewGeometry(dev, RTC_GEOMETRY_TYPE_TRIANGLE);
        rtcSetGeometryBuildQuality(rg, RTC_BUILD_QUALITY_REFIT);
        float *ev = rtcSetNewGeometryBuffer(rg, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3,
                                            3 * sizeof(float), m->nv);
        uint32_t *ei = rtcSetNewGeometryBuffer(rg, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3,
                                               3 * sizeof(uint32_t), m->nt);
        memcpy(ev, m->v, 3 * (size_t)m->nv * sizeof(float));
        memcpy(ei, m->idx, 3 * (size_t)m->nt * sizeof(uint32_t));
        rtcCommitGeometry(rg);
        rtcAttachGeometry(rs, rg);
        t_first = now_s();
        rtcCommitScene(rs);
        t_first = now_s() - t_first;

        double rf_rt[64], rf_em[64], rfu_rt[64], rfu_em[64];
        for (int r = 0; r < runs; r++) {
            const float *src = def[r % 2];
            double t0 = now_s();
            RTA_CHECK(rta_update_vertices(rctx, rid, src, m->nv));
            double t1 = now_s();
            RTA_CHECK(rta_end_frame(rctx));
            double t2 = now_s();
            rf_rt[r] = t2 - t1;
            rfu_rt[r] = t2 - t0;

            t0 = now_s();
            memcpy(ev, src, 3 * (size_t)m->nv * sizeof(float));
            rtcUpdateGeometryBuffer(rg, RTC_BUFFER_TYPE_VERTEX, 0);
            rtcCommitGeometry(rg);
            t1 = now_s();
            rtcCommitScene(rs);
            t2 = now_s();
            rf_em[r] = t2 - t1;
            rfu_em[r] = t2 - t0;
        }
        rt_stats(rctx, rid, &rst1);
        add_time_row(&tab, "refit: rta_end_frame vs rtcCommitScene (geometry REFIT)",
                     median(rf_rt, runs), median(rf_em, runs), NAN);
        add_time_row(&tab,
                     "refit incl. upload: rta_update_vertices + rta_end_frame vs memcpy + "
                     "rtcUpdateGeometryBuffer + rtcCommitGeometry + rtcCommitScene",
                     median(rfu_rt, runs), median(rfu_em, runs), NAN);

        /* Both now hold the last deformation: one primary pass each, untimed, to check hits. */
        {
            Engines e2;
            memset(&e2, 0, sizeof e2);
            e2.rt = rctx;
            e2.em = rs;
            e2.hits = xmalloc(npix * sizeof(RtaHit));
            Result a = result_new(npix), b = result_new(npix);
            rt_trace1(&e2, &prim, ord_row, W, &a);
            em_intersect1(&e2, &prim, ord_row, W, &b);
            g_bf_v = def[(runs - 1) % 2];
            agree_hits(&ag, "after refit: primary, BVH: rta_trace vs rtcIntersect1", &a, &b,
                       &prim);
            g_bf_v = m->v;
            result_free(&a);
            result_free(&b);
            free(e2.hits);
        }
        rtcReleaseGeometry(rg);
        rtcReleaseScene(rs);
        rta_context_free(rctx);
    }

    /* Print the scene --------------------------------------------------------------------- */
    printf("\n### %s: %u triangles, %u vertices\n\n", m->name, m->nt, m->nv);
    char tracing[256] = "";
    for (int g = 0; g < ENG_COUNT; g++)
        if (o->accel[g])
            snprintf(tracing + strlen(tracing), sizeof tracing - strlen(tracing), "%s%s %s",
                     tracing[0] ? ", " : "", ENG_NAME[g], build_name(tst[g].build));
    printf("%dx%d pinhole camera, %zu primary hits (%.1f%%); %d runs, medians. Tracing: rtanim "
           "%s (each engine's default builder%s), Embree MEDIUM quality%s.\n\n",
           W, W, nsec, 100.0 * (double)nsec / (double)npix, runs, tracing,
           o->accel[ENG_GRID] ? "; the grid also without macrocells and without mailboxing on "
                                "the primary rta_trace and 16x16 packet rows"
                              : "",
           o->robust ? ", RTC_SCENE_FLAG_ROBUST" : "");
    table_print(&tab);
    printf("\nrtanim builders (SAH cost under rtanim's shared cost model, the same for all "
           "engines; lower is better%s):\n\n",
           o->accel[ENG_GRID] ? "; the grid's weights each cell's cost by the chance a ray "
                                "enters it"
                              : "");
    printf("| rtanim builder | SAH cost | build, begin..end_object (median) | of which library "
           "build time (median of last_update_ms) | structure + mesh memory |\n");
    printf("| --- | ---: | ---: | ---: | ---: |\n");
    for (int b = 0; b < NBUILDS; b++)
        if (use_b[b])
            printf("| %s%s%s | %.2f | %.2f ms | %.2f ms | %.1f MiB |\n",
                   build_eng[b] != ENG_BVH ? ENG_NAME[build_eng[b]] : "",
                   build_eng[b] != ENG_BVH ? " " : "", build_name(builds[b]), bst[b].sah_cost,
                   median(bt[b], runs) * 1e3, median(lib_ms[b], runs),
                   (double)bst[b].memory_bytes / 1048576.0);
    printf("\nEmbree builds: LOW %.2f ms, MEDIUM %.2f ms, HIGH %.2f ms (medians of "
           "rtcCommitScene).",
           median(qt[0], runs) * 1e3, median(qt[1], runs) * 1e3, median(qt[2], runs) * 1e3);
    if (o->accel[ENG_BVH])
        printf(" Refit object: SAH cost %.2f at build, %.2f after the last refit; Embree's first "
               "(building) commit of the REFIT geometry took %.2f ms.",
               rst0.sah_cost, rst1.sah_cost, t_first * 1e3);
    printf("\n\n");
    printf("Hit agreement, from the last run of each row. A differing ray is settled by a "
           "double-precision brute force over all triangles (Moller-Trumbore, open interval): an "
           "engine is right when its t is within 1e-5 (relative) of the brute force's, or both "
           "miss; a tie at a shared edge counts as both right. At most %d rays per row are "
           "checked.\n\n",
           BF_CAP);
    agree_print(&ag);
    for (int g = 0; g < ENG_COUNT; g++) {
        if (g == ENG_BVH || !o->accel[g]) continue;
        printf("\n%s rows%s, from the same last runs: the share of rays with Embree's answer "
               "(hit/miss and triangle, or occlusion; ties count as differences), and how they "
               "differ from the BVH rows on the same rays (all engines use the same triangle "
               "test, so any difference is the traversal's).\n\n",
               ENG_NAME[g], g == ENG_GRID ? " (with the variants without macrocells and without "
                                            "mailboxing)"
                                          : "");
        other_agree_print(&oa[g]);
        printf("\nLowest %s agreement with Embree: %.3f%% (issue %d target: at least "
               "99.95%%)%s.\n",
               ENG_NAME[g], 100.0 * oa[g].min_same, ENG_ISSUE[g],
               oa[g].min_same < 0.9995 ? ": below the target" : "");
    }
    if (o->accel[ENG_GRID]) {
        char mc[2][24], mb[2][24];
        for (int i = 0; i < 2; i++) {
            fmt_ratio(mc[i], sizeof mc[i], grid_gain[0][i]);
            fmt_ratio(mb[i], sizeof mb[i], grid_gain[1][i]);
        }
        printf("\nGrid traversal options, primary rays (the default grid's speed over the speed "
               "without the option, same rays, medians): macrocells %s on rta_trace, %s on "
               "16x16 packets; mailboxing %s on rta_trace, %s on 16x16 packets.\n",
               mc[0], mc[1], mb[0], mb[1]);
    }
    fflush(stdout);

    for (int i = 0; i < 2; i++) free(def[i]);
    free(ord_row); free(ord4); free(ord8); free(ord16); free(ord_sec);
    free(prim.r); free(shadow.r); free(diffuse.r);
    result_free(&prim_em);
    free(e.hits); free(e.pkt); free(e.pkt_hit); free(e.rh16); free(e.r16); free(e.valid16);
}

/* ------------------------------------------------------------------------------------------ */

static int has_flag(const char *flags, const char *name) {
    size_t n = strlen(name);
    for (const char *p = flags; (p = strstr(p, name)) != NULL; p += n)
        if ((p == flags || p[-1] == ' ' || p[-1] == '\t') &&
            (p[n] == ' ' || p[n] == '\n' || p[n] == '\0'))
            return 1;
    return 0;
}

/* "model name" of the first CPU, and which of the wide vector extensions it reports. */
static void cpu_model(char *out, size_t n) {
    snprintf(out, n, "unknown");
    FILE *f = fopen("/proc/cpuinfo", "r");
    if (!f) return;
    static char line[8192];
    char model[256] = "unknown";
    int got_model = 0, got_flags = 0;
    char isa[64] = "";
    while ((!got_model || !got_flags) && fgets(line, sizeof line, f)) {
        char *c = strchr(line, ':');
        if (!c) continue;
        c++;
        while (*c == ' ' || *c == '\t') c++;
        if (!got_model && strncmp(line, "model name", 10) == 0) {
            c[strcspn(c, "\n")] = '\0';
            snprintf(model, sizeof model, "%s", c);
            got_model = 1;
        } else if (!got_flags && strncmp(line, "flags", 5) == 0) {
            snprintf(isa, sizeof isa, "%s%s%s", has_flag(c, "avx") ? " AVX" : "",
                     has_flag(c, "avx2") ? " AVX2" : "", has_flag(c, "avx512f") ? " AVX-512F" : "");
            got_flags = 1;
        }
    }
    fclose(f);
    snprintf(out, n, "%s; vector extensions:%s", model, isa[0] ? isa : " SSE only");
}

/* Peak resident memory of the whole process (both engines), to stderr. */
static void report_peak_rss(void) {
    FILE *f = fopen("/proc/self/status", "r");
    if (!f) return;
    char line[256];
    while (fgets(line, sizeof line, f))
        if (strncmp(line, "VmHWM:", 6) == 0) {
            line[strcspn(line, "\n")] = '\0';
            note("peak resident memory %s", line + 6 + strspn(line + 6, " \t"));
        }
    fclose(f);
}

static void usage(void) {
    fprintf(stderr,
            "usage: embree_vs_rtanim [--quick] [--runs N] [--size N] [--copies N]\n"
            "                        [--only bunny,armadillo,tiled] [--accel bvh,kd,grid]\n"
            "                        [--robust] [--verbose] [--scenes DIR] [--ppm DIR]\n"
            "  --quick      3 runs, a 256x256 image, 4 bunny copies (under a minute)\n"
            "  --runs N     repetitions per measurement, median reported (default 5, max 64)\n"
            "  --size N     image side in pixels (default 1024)\n"
            "  --copies N   bunny copies in the tiled scene (default 28: 2.1M triangles)\n"
            "  --only LIST  comma-separated subset of bunny, armadillo, tiled\n"
            "  --accel LIST rtanim engines with rows: any of bvh, kd, grid (default bvh,kd; all\n"
            "               three: bvh,kd,grid). Without bvh the speed / BVH speed ratios are\n"
            "               left out and there are no refit rows; grid adds its rows without\n"
            "               macrocells and without mailboxing\n"
            "  --robust     RTC_SCENE_FLAG_ROBUST on the Embree scenes\n"
            "  --verbose    print the first disagreeing rays of each row to stderr, with a\n"
            "               double-precision brute-force answer (slow on the big scene)\n"
            "  --scenes DIR folder with bunny.off and armadillo.off (default $RTANIM_SCENES)\n"
            "  --ppm DIR    also write each scene's primary image (Embree's hits) to DIR\n");
    exit(2);
}

int main(int argc, char **argv) {
    g_start = now_s();
    Opts o = {5, 1024, 28, 0, 0, {1, 1, 0}, NULL, NULL, NULL}; /* --accel bvh,kd */
    int runs_set = 0, size_set = 0, copies_set = 0;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        if (!strcmp(a, "--quick")) o.quick = 1;
        else if (!strcmp(a, "--robust")) o.robust = 1;
        else if (!strcmp(a, "--verbose")) g_verbose = 1;
        else if (!strcmp(a, "--runs") && i + 1 < argc) { o.runs = atoi(argv[++i]); runs_set = 1; }
        else if (!strcmp(a, "--size") && i + 1 < argc) { o.size = atoi(argv[++i]); size_set = 1; }
        else if (!strcmp(a, "--copies") && i + 1 < argc) {
            o.copies = atoi(argv[++i]);
            copies_set = 1;
        }
        else if (!strcmp(a, "--only") && i + 1 < argc) o.only = argv[++i];
        else if (!strcmp(a, "--accel") && i + 1 < argc) {
            char buf[64];
            snprintf(buf, sizeof buf, "%s", argv[++i]);
            int any = 0;
            memset(o.accel, 0, sizeof o.accel);
            for (char *save = NULL, *t = strtok_r(buf, ",", &save); t;
                 t = strtok_r(NULL, ",", &save)) {
                int g = 0;
                while (g < ENG_COUNT && strcmp(t, ENG_KEY[g]) != 0) g++;
                if (g == ENG_COUNT) usage();
                o.accel[g] = any = 1;
            }
            if (!any) usage();
        }
        else if (!strcmp(a, "--scenes") && i + 1 < argc) o.scenes = argv[++i];
        else if (!strcmp(a, "--ppm") && i + 1 < argc) o.ppm = argv[++i];
        else usage();
    }
    if (o.quick) {
        if (!runs_set) o.runs = 3;
        if (!size_set) o.size = 256;
        if (!copies_set) o.copies = 4;
    }
    if (!o.scenes) o.scenes = getenv("RTANIM_SCENES");
    if (!o.scenes) die("no scenes folder: pass --scenes DIR or set RTANIM_SCENES");
    if (o.runs < 1 || o.runs > 64) die("--runs must be 1..64");
    if (o.size < 16 || o.size > 8192) die("--size must be 16..8192");
    if (o.copies < 1 || o.copies > 1000) die("--copies must be 1..1000");

    RTCDevice dev = rtcNewDevice("threads=2");
    if (!dev) die("rtcNewDevice failed (error %d)", (int)rtcGetDeviceError(NULL));
    rtcSetDeviceErrorFunction(dev, embree_error, NULL);

    char cpu[256];
    cpu_model(cpu, sizeof cpu);
    long ev = (long)rtcGetDeviceProperty(dev, RTC_DEVICE_PROPERTY_VERSION);
    long n16 = (long)rtcGetDeviceProperty(dev, RTC_DEVICE_PROPERTY_NATIVE_RAY16_SUPPORTED);
    long task = (long)rtcGetDeviceProperty(dev, RTC_DEVICE_PROPERTY_TASKING_SYSTEM);
    const char *task_name = task == 0 ? "internal" : task == 1 ? "TBB" : task == 2 ? "PPL" : "?";

    printf("## rtanim vs Embree\n\n");
    printf("- CPU: %s (%ld logical cores online)\n", cpu, sysconf(_SC_NPROCESSORS_ONLN));
    printf("- Embree %ld.%ld.%ld (rtcGetDeviceProperty VERSION = %ld; native 16-wide packets: "
           "%s; tasking: %s), device config \"threads=2\"\n",
           ev / 10000, (ev / 100) % 100, ev % 100, ev, n16 ? "yes" : "no", task_name);
    printf("- rtanim %s (header %d.%d.%d), rta_context_new(2)\n", rta_version(),
           RTA_VERSION_MAJOR, RTA_VERSION_MINOR, RTA_VERSION_PATCH);
    char engines[64] = "";
    int left = 0; /* engines still to list */
    for (int g = 0; g < ENG_COUNT; g++) left += o.accel[g];
    for (int g = 0; g < ENG_COUNT; g++)
        if (o.accel[g]) {
            left--;
            snprintf(engines + strlen(engines), sizeof engines - strlen(engines), "%s%s",
                     !engines[0] ? "" : left ? ", " : " and ", ENG_NAME[g]);
        }
    printf("- rtanim engines: %s, each with its default builder for tracing%s\n", engines,
           o.accel[ENG_GRID] ? " (and the grid without macrocells, without mailboxing)" : "");
    printf("- rtanim and Embree build with 2 threads; all tracing is single-threaded on the main "
           "thread (per-core ray rates)\n");
    printf("- %d runs per measurement, median reported; %dx%d image; tiled scene of %d bunny "
           "copies%s%s\n",
           o.runs, o.size, o.size, o.copies, o.robust ? "; Embree scenes RTC_SCENE_FLAG_ROBUST" : "",
           o.quick ? " (--quick)" : "");
    fflush(stdout);

    char path[4096];
    Mesh bunny;
    memset(&bunny, 0, sizeof bunny);
    int need_bunny = want(&o, "bunny") || want(&o, "tiled");
    if (need_bunny) {
        snprintf(path, sizeof path, "%s/bunny.off", o.scenes);
        bunny = load_off(path, "bunny.off");
    }
    if (want(&o, "bunny")) bench_scene(&bunny, dev, &o);
    if (want(&o, "armadillo")) {
        snprintf(path, sizeof path, "%s/armadillo.off", o.scenes);
        Mesh arm = load_off(path, "armadillo.off");
        bench_scene(&arm, dev, &o);
        mesh_free(&arm);
    }
    if (want(&o, "tiled")) {
        Mesh t = tile_mesh(&bunny, o.copies);
        bench_scene(&t, dev, &o);
        mesh_free(&t);
    }
    if (need_bunny) mesh_free(&bunny);
    rtcReleaseDevice(dev);
    report_peak_rss();
    return 0;
}
