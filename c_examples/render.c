/*
 * render.c - renders a mesh with ray packets and shadow rays, writes a PPM,
 * and cross-checks librtanim against an independent brute-force tracer.
 *
 * usage: render [mesh.off | --builtin] [out.ppm]
 *
 * Without a mesh (or with --builtin) a procedural scene is used: spheres and
 * tori placed through the matrix stack.  Either way a ground plane is added
 * under the subject so that shadows are visible.
 *
 * Checks (exit status 1 if any fails):
 *  (a) a deterministic sample of primary rays is traced again by brute force
 *      over every world-space triangle, in double precision;
 *  (b) packet results equal rta_trace / rta_occluded single-ray results bit
 *      for bit, and occlusion agrees with closest-hit tracing;
 *  (c) the subject is actually visible (enough pixels hit).
 */
#if !defined(_WIN32) && !defined(_POSIX_C_SOURCE)
#define _POSIX_C_SOURCE 199309L /* clock_gettime: C99 alone has no wall clock */
#endif
#include <ctype.h>
#include <errno.h>
#include <float.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "rtanim.h"

#define WIDTH 512
#define HEIGHT 512
#define NPIX (WIDTH * HEIGHT)
#define TILE 8
#define PI 3.14159265358979323846
#define MAX_INST 16
#define MAX_DEPTH 16

/* The brute force costs samples * triangles ray-triangle tests; this budget
 * keeps it to a few tenths of a second even on the 75k-triangle bunny. */
#define BF_BUDGET 6.0e7
#define BF_MIN_SAMPLES 1000
#define BF_MAX_SAMPLES 4096
/* "Near an edge", in barycentric units: far above float rounding of the
 * library for the meshes used here, far below any real geometric error. */
#define BARY_EPS 1e-4
#define T_REL_TOL 1e-4
#define UV_TOL 2e-3

/* The sample pattern multiplies by an odd constant modulo NPIX, which visits
 * distinct pixels only when NPIX is a power of two. */
typedef char npix_is_a_power_of_two[(NPIX & (NPIX - 1)) == 0 ? 1 : -1];

static double now_sec(void)
{
#if defined(CLOCK_MONOTONIC)
    struct timespec ts;
    if (clock_gettime(CLOCK_MONOTONIC, &ts) == 0)
        return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
#endif
    return (double)clock() / CLOCKS_PER_SEC;
}

static int lib_ok(const RtaContext *ctx, RtaStatus st, const char *call)
{
    if (st == RTA_OK)
        return 1;
    fprintf(stderr, "error: %s returned %d: %s\n", call, (int)st, rta_last_error(ctx));
    return 0;
}
/* Used inside helpers that return 1 on success and 0 on failure. */
#define TRY(ctx, call)                   \
    do {                                 \
        if (!lib_ok((ctx), (call), #call)) \
            return 0;                    \
    } while (0)

/* ------------------------------------------------------------------ vectors */

static double dot3(const double a[3], const double b[3]) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

static void cross3(double r[3], const double a[3], const double b[3])
{
    double x = a[1] * b[2] - a[2] * b[1];
    double y = a[2] * b[0] - a[0] * b[2];
    double z = a[0] * b[1] - a[1] * b[0];
    r[0] = x; r[1] = y; r[2] = z;
}

static void sub3(double r[3], const double a[3], const double b[3])
{
    r[0] = a[0] - b[0]; r[1] = a[1] - b[1]; r[2] = a[2] - b[2];
}

static void normalize3(double v[3])
{
    double len = sqrt(dot3(v, v));
    if (len > 0.0) {
        v[0] /= len; v[1] /= len; v[2] /= len;
    }
}

/* ----------------------------------------------------------------- matrices */
/* 3x4 row-major affine matrices, the library's layout, in double. */

static void mat_identity(double m[12])
{
    memset(m, 0, 12 * sizeof m[0]);
    m[0] = m[5] = m[10] = 1.0;
}

/* r = a * b, as if both had a fourth row (0 0 0 1). */
static void mat_mul(double r[12], const double a[12], const double b[12])
{
    double t[12];
    int i, j;
    for (i = 0; i < 3; i++)
        for (j = 0; j < 4; j++)
            t[i * 4 + j] = a[i * 4] * b[j] + a[i * 4 + 1] * b[4 + j] + a[i * 4 + 2] * b[8 + j] +
                           (j == 3 ? a[i * 4 + 3] : 0.0);
    memcpy(r, t, sizeof t);
}

static void mat_point(const double m[12], const double p[3], double out[3])
{
    int i;
    for (i = 0; i < 3; i++)
        out[i] = m[i * 4] * p[0] + m[i * 4 + 1] * p[1] + m[i * 4 + 2] * p[2] + m[i * 4 + 3];
}

/* Rotation by deg degrees about an axis, right-handed, as glRotate. */
static void mat_rotation(double r[12], double deg, double ax, double ay, double az)
{
    double a[3] = { ax, ay, az }, c, s, k, x, y, z;
    normalize3(a);
    x = a[0]; y = a[1]; z = a[2];
    c = cos(deg * PI / 180.0);
    s = sin(deg * PI / 180.0);
    k = 1.0 - c;
    mat_identity(r);
    r[0] = x * x * k + c;     r[1] = x * y * k - z * s; r[2] = x * z * k + y * s;
    r[4] = y * x * k + z * s; r[5] = y * y * k + c;     r[6] = y * z * k - x * s;
    r[8] = z * x * k - y * s; r[9] = z * y * k + x * s; r[10] = z * z * k + c;
}

/* ------------------------------------------------------------------- meshes */

typedef struct {
    float *xyz;
    uint32_t nv;
    uint32_t *idx;
    uint32_t nt;
} Mesh;

static void mesh_free(Mesh *m)
{
    free(m->xyz);
    free(m->idx);
    memset(m, 0, sizeof *m);
}

static int mesh_alloc(Mesh *m, size_t nv, size_t nt)
{
    m->xyz = malloc(nv * 3 * sizeof(float));
    m->idx = malloc(nt * 3 * sizeof(uint32_t));
    m->nv = (uint32_t)nv;
    m->nt = (uint32_t)nt;
    if (!m->xyz || !m->idx) {
        fprintf(stderr, "error: out of memory for a mesh of %lu triangles\n", (unsigned long)nt);
        mesh_free(m);
        return 0;
    }
    return 1;
}

static void set_vertex(Mesh *m, uint32_t i, double x, double y, double z)
{
    m->xyz[3 * i] = (float)x;
    m->xyz[3 * i + 1] = (float)y;
    m->xyz[3 * i + 2] = (float)z;
}

static void set_tri(Mesh *m, uint32_t i, uint32_t a, uint32_t b, uint32_t c)
{
    m->idx[3 * i] = a;
    m->idx[3 * i + 1] = b;
    m->idx[3 * i + 2] = c;
}

/* Square [-1,1]^2 in the y = 0 plane, n x n cells, normals up. */
static int make_plane(Mesh *m, uint32_t n)
{
    uint32_t i, j, t = 0;
    if (!mesh_alloc(m, (size_t)(n + 1) * (n + 1), (size_t)2 * n * n))
        return 0;
    for (j = 0; j <= n; j++)
        for (i = 0; i <= n; i++)
            set_vertex(m, j * (n + 1) + i, -1.0 + 2.0 * i / n, 0.0, -1.0 + 2.0 * j / n);
    for (j = 0; j < n; j++)
        for (i = 0; i < n; i++) {
            uint32_t a = j * (n + 1) + i, b = a + 1, c = a + n + 1, d = c + 1;
            set_tri(m, t++, a, c, b);
            set_tri(m, t++, b, c, d);
        }
    return 1;
}

/* Unit sphere from latitude rings.  Ring vertices are shared through
 * wrapped indices, not duplicated, so the surface has no cracks. */
static int make_sphere(Mesh *m, uint32_t slices, uint32_t stacks)
{
    uint32_t r, s, t = 0, south = 1 + (stacks - 1) * slices;
    if (!mesh_alloc(m, (size_t)south + 1, (size_t)2 * slices * (stacks - 1)))
        return 0;
    set_vertex(m, 0, 0.0, 1.0, 0.0);
    for (r = 1; r < stacks; r++) {
        double phi = PI * r / stacks;
        for (s = 0; s < slices; s++) {
            double th = 2.0 * PI * s / slices;
            set_vertex(m, 1 + (r - 1) * slices + s, sin(phi) * cos(th), cos(phi), sin(phi) * sin(th));
        }
    }
    set_vertex(m, south, 0.0, -1.0, 0.0);
    for (s = 0; s < slices; s++) {
        uint32_t s1 = (s + 1) % slices;
        set_tri(m, t++, 0, 1 + s1, 1 + s);
        for (r = 1; r + 1 < stacks; r++) {
            uint32_t a = 1 + (r - 1) * slices + s, b = 1 + (r - 1) * slices + s1;
            uint32_t c = a + slices, d = b + slices;
            set_tri(m, t++, a, b, c);
            set_tri(m, t++, b, d, c);
        }
        set_tri(m, t++, 1 + (stacks - 2) * slices + s, 1 + (stacks - 2) * slices + s1, south);
    }
    return 1;
}

/* Torus around the y axis, ring radius R, tube radius rt. */
static int make_torus(Mesh *m, double R, double rt, uint32_t nu, uint32_t nv)
{
    uint32_t i, j, t = 0;
    if (!mesh_alloc(m, (size_t)nu * nv, (size_t)2 * nu * nv))
        return 0;
    for (i = 0; i < nu; i++)
        for (j = 0; j < nv; j++) {
            double u = 2.0 * PI * i / nu, v = 2.0 * PI * j / nv;
            set_vertex(m, i * nv + j, (R + rt * cos(v)) * cos(u), rt * sin(v), (R + rt * cos(v)) * sin(u));
        }
    for (i = 0; i < nu; i++)
        for (j = 0; j < nv; j++) {
            uint32_t i1 = (i + 1) % nu, j1 = (j + 1) % nv;
            uint32_t a = i * nv + j, b = i1 * nv + j, c = i * nv + j1, d = i1 * nv + j1;
            set_tri(m, t++, a, c, b);
            set_tri(m, t++, c, d, b);
        }
    return 1;
}

/* --------------------------------------------------------------- OFF reader */

typedef struct {
    FILE *f;
    const char *path;
    unsigned long line;
    char *buf;
    size_t cap;
} Reader;

/* Reads the next line that still has content once a '#' comment is cut off.
 * Returns 1 with the text in r->buf, 0 at end of file, -1 on error. */
static int next_line(Reader *r)
{
    for (;;) {
        size_t len = 0;
        int c;
        const char *p;
        while ((c = getc(r->f)) != EOF && c != '\n') {
            if (len + 1 >= r->cap) {
                size_t cap = r->cap ? 2 * r->cap : 256;
                char *nb = realloc(r->buf, cap);
                if (!nb) {
                    fprintf(stderr, "%s:%lu: out of memory\n", r->path, r->line + 1);
                    return -1;
                }
                r->buf = nb;
                r->cap = cap;
            }
            r->buf[len++] = (char)c;
        }
        if (c == EOF && ferror(r->f)) {
            fprintf(stderr, "%s: read error: %s\n", r->path, strerror(errno));
            return -1;
        }
        if (c == EOF && len == 0)
            return 0;
        r->line++;
        if (!r->buf) /* an empty first line before any allocation */
            continue;
        r->buf[len] = '\0';
        {
            char *hash = strchr(r->buf, '#');
            if (hash)
                *hash = '\0';
        }
        for (p = r->buf; isspace((unsigned char)*p); p++)
            ;
        if (*p)
            return 1;
        if (c == EOF)
            return 0;
    }
}

static int at_token_end(const char *p) { return *p == '\0' || isspace((unsigned char)*p); }

static int parse_u32(const char **p, uint32_t *out)
{
    char *end;
    unsigned long v;
    while (isspace((unsigned char)**p))
        (*p)++;
    if (!isdigit((unsigned char)**p)) /* strtoul would accept "-1" */
        return 0;
    errno = 0;
    v = strtoul(*p, &end, 10);
    if (errno || v > 0xFFFFFFFFul || !at_token_end(end))
        return 0;
    *out = (uint32_t)v;
    *p = end;
    return 1;
}

static int parse_coord(const char **p, float *out)
{
    char *end;
    double v;
    errno = 0;
    v = strtod(*p, &end);
    if (end == *p || !at_token_end(end) || !(fabs(v) <= FLT_MAX))
        return 0;
    *out = (float)v;
    *p = end;
    return 1;
}

static int only_space(const char *p)
{
    while (isspace((unsigned char)*p))
        p++;
    return *p == '\0';
}

/* Loads an ASCII OFF file; polygons are split into fans of triangles.
 * Prints "path:line: problem" and returns 0 on any malformed input. */
static int load_off(const char *path, Mesh *m)
{
    Reader r;
    const char *p;
    uint32_t nv = 0, nf = 0, ne = 0, i, k;
    size_t cap_t, nt = 0;
    int st, ok = 0;

    memset(m, 0, sizeof *m);
    memset(&r, 0, sizeof r);
    r.path = path;
    r.f = fopen(path, "rb");
    if (!r.f) {
        fprintf(stderr, "%s: cannot open: %s\n", path, strerror(errno));
        return 0;
    }

    if ((st = next_line(&r)) <= 0) {
        if (st == 0)
            fprintf(stderr, "%s: empty file, expected an OFF header\n", path);
        goto done;
    }
    for (p = r.buf; isspace((unsigned char)*p); p++)
        ;
    if (strncmp(p, "OFF", 3) != 0 || !at_token_end(p + 3)) {
        fprintf(stderr, "%s:%lu: expected the header 'OFF' (only plain ASCII OFF is read)\n", path, r.line);
        goto done;
    }
    p += 3;
    if (only_space(p)) { /* counts usually follow on their own line */
        if ((st = next_line(&r)) <= 0) {
            if (st == 0)
                fprintf(stderr, "%s: file ends before the vertex/face counts\n", path);
            goto done;
        }
        p = r.buf;
    }
    if (!parse_u32(&p, &nv) || !parse_u32(&p, &nf) || !(only_space(p) || parse_u32(&p, &ne)) || !only_space(p)) {
        fprintf(stderr, "%s:%lu: expected 'vertex_count face_count edge_count'\n", path, r.line);
        goto done;
    }
    if (nv < 3 || nf < 1) {
        fprintf(stderr, "%s:%lu: %lu vertices and %lu faces: nothing to render\n", path, r.line,
                (unsigned long)nv, (unsigned long)nf);
        goto done;
    }
    /* The library takes uint32 counts of floats (3 per vertex). */
    if (nv > 0xFFFFFFFFu / 3 || (double)nv * 3.0 * sizeof(float) > (double)SIZE_MAX) {
        fprintf(stderr, "%s:%lu: too many vertices (%lu)\n", path, r.line, (unsigned long)nv);
        goto done;
    }
    m->nv = nv;
    m->xyz = malloc((size_t)nv * 3 * sizeof(float));
    cap_t = nf;
    m->idx = malloc(cap_t * 3 * sizeof(uint32_t));
    if (!m->xyz || !m->idx) {
        fprintf(stderr, "%s: out of memory for %lu vertices, %lu faces\n", path, (unsigned long)nv,
                (unsigned long)nf);
        goto done;
    }

    for (i = 0; i < nv; i++) {
        if ((st = next_line(&r)) <= 0) {
            if (st == 0)
                fprintf(stderr, "%s: file ends after %lu of %lu vertices\n", path, (unsigned long)i,
                        (unsigned long)nv);
            goto done;
        }
        p = r.buf;
        for (k = 0; k < 3; k++)
            if (!parse_coord(&p, &m->xyz[3 * (size_t)i + k]))
                break;
        if (k < 3 || !only_space(p)) {
            fprintf(stderr, "%s:%lu: vertex %lu: expected three finite numbers 'x y z'\n", path, r.line,
                    (unsigned long)i);
            goto done;
        }
    }

    for (i = 0; i < nf; i++) {
        uint32_t n, first = 0, prev = 0, cur;
        if ((st = next_line(&r)) <= 0) {
            if (st == 0)
                fprintf(stderr, "%s: file ends after %lu of %lu faces\n", path, (unsigned long)i,
                        (unsigned long)nf);
            goto done;
        }
        p = r.buf;
        if (!parse_u32(&p, &n) || n < 3) {
            fprintf(stderr, "%s:%lu: face %lu: expected a vertex count of at least 3\n", path, r.line,
                    (unsigned long)i);
            goto done;
        }
        for (k = 0; k < n; k++) {
            if (!parse_u32(&p, &cur) || cur >= nv) {
                fprintf(stderr, "%s:%lu: face %lu: vertex index %lu missing, malformed or not below %lu\n",
                        path, r.line, (unsigned long)i, (unsigned long)k, (unsigned long)nv);
                goto done;
            }
            if (k == 0)
                first = cur;
            if (k >= 2) { /* fan: (first, previous, current) keeps the polygon's winding */
                if (nt == cap_t) {
                    uint32_t *ni;
                    if (cap_t >= 0xFFFFFFFFu / 2) {
                        fprintf(stderr, "%s:%lu: too many triangles\n", path, r.line);
                        goto done;
                    }
                    cap_t *= 2;
                    ni = realloc(m->idx, cap_t * 3 * sizeof(uint32_t));
                    if (!ni) {
                        fprintf(stderr, "%s: out of memory for triangles\n", path);
                        goto done;
                    }
                    m->idx = ni;
                }
                m->idx[3 * nt] = first;
                m->idx[3 * nt + 1] = prev;
                m->idx[3 * nt + 2] = cur;
                nt++;
            }
            prev = cur;
        }
        /* Anything after the indices (OFF allows a face colour) is ignored. */
    }
    if ((st = next_line(&r)) < 0)
        goto done;
    if (st > 0)
        fprintf(stderr, "%s:%lu: warning: ignoring content after the last face\n", path, r.line);
    m->nt = (uint32_t)nt;
    ok = 1;

done:
    fclose(r.f);
    free(r.buf);
    if (!ok)
        mesh_free(m);
    return ok;
}

/* -------------------------------------------------------------------- scene */

typedef struct {
    RtaInstanceId id;
    RtaObjectId obj;
    const Mesh *mesh;
    double m[12];     /* world matrix, mirrored in C from the stack calls */
    size_t first_tri; /* its first triangle in the brute-force list */
    double color[3];
} Inst;

/* The library's matrix stack is mirrored in double precision so that the
 * brute force sees where instances should be, not where the library put them. */
typedef struct {
    RtaContext *ctx;
    double cur[12];
    double stack[MAX_DEPTH][12];
    int depth;
    Inst inst[MAX_INST];
    int ninst;
} Scene;

static int sc_load_identity(Scene *sc)
{
    mat_identity(sc->cur);
    TRY(sc->ctx, rta_load_identity(sc->ctx));
    return 1;
}

static int sc_translate(Scene *sc, float x, float y, float z)
{
    double t[12];
    mat_identity(t);
    t[3] = x; t[7] = y; t[11] = z;
    mat_mul(sc->cur, sc->cur, t);
    TRY(sc->ctx, rta_translate(sc->ctx, x, y, z));
    return 1;
}

static int sc_rotate(Scene *sc, float deg, float ax, float ay, float az)
{
    double t[12];
    mat_rotation(t, deg, ax, ay, az);
    mat_mul(sc->cur, sc->cur, t);
    TRY(sc->ctx, rta_rotate(sc->ctx, deg, ax, ay, az));
    return 1;
}

static int sc_scale(Scene *sc, float x, float y, float z)
{
    double t[12];
    mat_identity(t);
    t[0] = x; t[5] = y; t[10] = z;
    mat_mul(sc->cur, sc->cur, t);
    TRY(sc->ctx, rta_scale(sc->ctx, x, y, z));
    return 1;
}

static int sc_push(Scene *sc)
{
    if (sc->depth == MAX_DEPTH) {
        fprintf(stderr, "error: matrix stack mirror is full\n");
        return 0;
    }
    memcpy(sc->stack[sc->depth++], sc->cur, sizeof sc->cur);
    TRY(sc->ctx, rta_push_matrix(sc->ctx));
    return 1;
}

static int sc_pop(Scene *sc)
{
    if (sc->depth == 0) {
        fprintf(stderr, "error: matrix stack mirror is empty\n");
        return 0;
    }
    memcpy(sc->cur, sc->stack[--sc->depth], sizeof sc->cur);
    TRY(sc->ctx, rta_pop_matrix(sc->ctx));
    return 1;
}

/* Defines an object from a mesh.  The triangles go in two pushes of the same
 * vertex array so the example relies on prim_id continuing across pushes. */
static int add_object(Scene *sc, const Mesh *m, RtaObjectId *obj)
{
    uint32_t half = m->nt / 2;
    TRY(sc->ctx, rta_begin_object(sc->ctx, RTA_ACCEL_AUTO, RTA_MOTION_STATIC, obj));
    if (half > 0)
        TRY(sc->ctx, rta_push_triangles(sc->ctx, m->xyz, m->nv, m->idx, half));
    TRY(sc->ctx, rta_push_triangles(sc->ctx, m->xyz, m->nv, m->idx + 3 * (size_t)half, m->nt - half));
    TRY(sc->ctx, rta_end_object(sc->ctx));
    return 1;
}

static int sc_instantiate(Scene *sc, RtaObjectId obj, const Mesh *mesh, double r, double g, double b)
{
    Inst *in;
    if (sc->ninst == MAX_INST) {
        fprintf(stderr, "error: too many instances\n");
        return 0;
    }
    in = &sc->inst[sc->ninst];
    TRY(sc->ctx, rta_instantiate(sc->ctx, obj, &in->id));
    in->obj = obj;
    in->mesh = mesh;
    memcpy(in->m, sc->cur, sizeof in->m);
    in->color[0] = r; in->color[1] = g; in->color[2] = b;
    sc->ninst++;
    return 1;
}

static const Inst *find_inst(const Scene *sc, RtaInstanceId id)
{
    int i;
    for (i = 0; i < sc->ninst; i++)
        if (sc->inst[i].id == id)
            return &sc->inst[i];
    return NULL;
}

/* Two spheres and two tori, with nested push/pop, rotations and a
 * non-uniform scale (which must also transform the normals correctly). */
static int build_builtin(Scene *sc, Mesh *sphere, Mesh *torus)
{
    RtaObjectId so, to;
    if (!make_sphere(sphere, 48, 24) || !make_torus(torus, 1.0, 0.3, 64, 24))
        return 0;
    if (!add_object(sc, sphere, &so) || !add_object(sc, torus, &to))
        return 0;
    return sc_load_identity(sc) &&
           /* unit sphere resting on y = 0 */
           sc_push(sc) && sc_translate(sc, 0.0f, 1.0f, 0.0f) &&
           sc_instantiate(sc, so, sphere, 0.9, 0.3, 0.25) && sc_pop(sc) &&
           /* squashed sphere */
           sc_push(sc) && sc_translate(sc, -2.2f, 0.5f, 0.9f) && sc_scale(sc, 0.9f, 0.5f, 0.9f) &&
           sc_instantiate(sc, so, sphere, 0.3, 0.8, 0.35) && sc_pop(sc) &&
           /* lying torus with a small sphere in its hole, placed relative to it */
           sc_push(sc) && sc_translate(sc, 2.2f, 0.3f, 0.2f) && sc_rotate(sc, 30.0f, 0.0f, 1.0f, 0.0f) &&
           sc_instantiate(sc, to, torus, 0.95, 0.75, 0.2) &&
           sc_push(sc) && sc_translate(sc, 0.0f, 0.05f, 0.0f) && sc_scale(sc, 0.35f, 0.35f, 0.35f) &&
           sc_instantiate(sc, so, sphere, 0.85, 0.85, 0.9) && sc_pop(sc) && sc_pop(sc) &&
           /* standing torus, turned about y, then stood up about x */
           sc_push(sc) && sc_translate(sc, 0.3f, 1.1f, -2.0f) && sc_rotate(sc, 20.0f, 0.0f, 1.0f, 0.0f) &&
           sc_rotate(sc, 90.0f, 1.0f, 0.0f, 0.0f) && sc_scale(sc, 0.8f, 0.8f, 0.8f) &&
           sc_instantiate(sc, to, torus, 0.3, 0.45, 0.95) && sc_pop(sc);
}

/* Bounds of every instance so far, from the mirrored matrices. */
static void scene_bounds(const Scene *sc, double lo[3], double hi[3])
{
    int i, k;
    uint32_t v;
    for (k = 0; k < 3; k++) {
        lo[k] = INFINITY;
        hi[k] = -INFINITY;
    }
    for (i = 0; i < sc->ninst; i++) {
        const Inst *in = &sc->inst[i];
        for (v = 0; v < in->mesh->nv; v++) {
            double p[3], w[3];
            for (k = 0; k < 3; k++)
                p[k] = in->mesh->xyz[3 * (size_t)v + k];
            mat_point(in->m, p, w);
            for (k = 0; k < 3; k++) {
                if (w[k] < lo[k]) lo[k] = w[k];
                if (w[k] > hi[k]) hi[k] = w[k];
            }
        }
    }
}

/* ------------------------------------------------------------- brute force */

typedef struct {
    double v0[3], e1[3], e2[3];
} WTri;

typedef struct {
    double t, u, v;   /* closest hit strictly inside a triangle */
    size_t tri;       /* its index, SIZE_MAX if none */
    double loose_t;   /* closest hit allowing BARY_EPS outside the edges */
    double robust_t;  /* closest hit at least BARY_EPS inside the edges */
} BfHit;

/* World-space triangles of every instance, in instance and prim_id order. */
static WTri *world_triangles(Scene *sc, size_t *count)
{
    size_t total = 0, n = 0;
    int i;
    WTri *tris;
    for (i = 0; i < sc->ninst; i++)
        total += sc->inst[i].mesh->nt;
    tris = malloc(total * sizeof *tris);
    if (!tris) {
        fprintf(stderr, "error: out of memory for %lu world triangles\n", (unsigned long)total);
        return NULL;
    }
    for (i = 0; i < sc->ninst; i++) {
        Inst *in = &sc->inst[i];
        uint32_t t;
        in->first_tri = n;
        for (t = 0; t < in->mesh->nt; t++, n++) {
            double w[3][3];
            int c, k;
            for (c = 0; c < 3; c++) {
                double p[3];
                const float *src = in->mesh->xyz + 3 * (size_t)in->mesh->idx[3 * (size_t)t + c];
                for (k = 0; k < 3; k++)
                    p[k] = src[k];
                mat_point(in->m, p, w[c]);
            }
            memcpy(tris[n].v0, w[0], sizeof w[0]);
            sub3(tris[n].e1, w[1], w[0]);
            sub3(tris[n].e2, w[2], w[0]);
        }
    }
    *count = total;
    return tris;
}

/* Moller-Trumbore without the inside test; 0 if the ray is parallel. */
static int mt_raw(const WTri *tr, const double *ray, double *t, double *u, double *v)
{
    double p[3], s[3], q[3], det, inv;
    cross3(p, ray + 3, tr->e2);
    det = dot3(tr->e1, p);
    if (det == 0.0)
        return 0;
    inv = 1.0 / det;
    sub3(s, ray, tr->v0);
    *u = dot3(s, p) * inv;
    cross3(q, s, tr->e1);
    *v = dot3(ray + 3, q) * inv;
    *t = dot3(tr->e2, q) * inv;
    return 1;
}

/* rays: n records of (org xyz, dir xyz, tnear, tfar).  Triangles are the
 * outer loop so that each is read once while the rays stay in cache. */
static void brute_force(const WTri *tris, size_t ntri, const double *rays, BfHit *out, size_t n)
{
    size_t i, k;
    for (k = 0; k < n; k++) {
        out[k].t = out[k].loose_t = out[k].robust_t = INFINITY;
        out[k].u = out[k].v = 0.0;
        out[k].tri = SIZE_MAX;
    }
    for (i = 0; i < ntri; i++) {
        const WTri *tr = &tris[i];
        for (k = 0; k < n; k++) {
            const double *r = rays + 8 * k;
            double p[3], s[3], q[3], det, inv, t, u, v, m;
            /* Moller-Trumbore, leaving as early as possible. */
            cross3(p, r + 3, tr->e2);
            det = dot3(tr->e1, p);
            if (det == 0.0)
                continue;
            inv = 1.0 / det;
            sub3(s, r, tr->v0);
            u = dot3(s, p) * inv;
            if (u < -BARY_EPS || u > 1.0 + BARY_EPS)
                continue;
            cross3(q, s, tr->e1);
            v = dot3(r + 3, q) * inv;
            if (v < -BARY_EPS || u + v > 1.0 + BARY_EPS)
                continue;
            t = dot3(tr->e2, q) * inv;
            if (!(t > r[6] && t < r[7]))
                continue;
            m = u < v ? u : v;
            if (1.0 - u - v < m)
                m = 1.0 - u - v;
            if (t < out[k].loose_t)
                out[k].loose_t = t;
            if (m >= BARY_EPS && t < out[k].robust_t)
                out[k].robust_t = t;
            if (m >= 0.0 && t < out[k].t) {
                out[k].t = t;
                out[k].u = u;
                out[k].v = v;
                out[k].tri = i;
            }
        }
    }
}

static int rel_close(double a, double b, double tol) { return fabs(a - b) <= tol * fabs(b); }

/* ------------------------------------------------------------------- camera */

typedef struct {
    double eye[3], fwd[3], right[3], up[3], tan_half;
} Camera;

static void camera_ray(const Camera *cam, int px, int py, RtaRay *ray)
{
    double sx = ((px + 0.5) / WIDTH * 2.0 - 1.0) * cam->tan_half * ((double)WIDTH / HEIGHT);
    double sy = (1.0 - (py + 0.5) / HEIGHT * 2.0) * cam->tan_half;
    ray->org_x = (float)cam->eye[0];
    ray->org_y = (float)cam->eye[1];
    ray->org_z = (float)cam->eye[2];
    ray->dir_x = (float)(cam->fwd[0] + sx * cam->right[0] + sy * cam->up[0]);
    ray->dir_y = (float)(cam->fwd[1] + sx * cam->right[1] + sy * cam->up[1]);
    ray->dir_z = (float)(cam->fwd[2] + sx * cam->right[2] + sy * cam->up[2]);
    ray->tnear = 0.0f;
    ray->tfar = INFINITY;
}

static void packet_set(RtaPacket *pk, uint32_t k, const RtaRay *r)
{
    pk->org_x[k] = r->org_x; pk->org_y[k] = r->org_y; pk->org_z[k] = r->org_z;
    pk->dir_x[k] = r->dir_x; pk->dir_y[k] = r->dir_y; pk->dir_z[k] = r->dir_z;
    pk->tnear[k] = r->tnear; pk->tfar[k] = r->tfar;
}

static RtaHit packet_get(const RtaPacketHit *ph, uint32_t k)
{
    RtaHit h;
    h.t = ph->t[k]; h.u = ph->u[k]; h.v = ph->v[k];
    h.ng_x = ph->ng_x[k]; h.ng_y = ph->ng_y[k]; h.ng_z = ph->ng_z[k];
    h.prim_id = ph->prim_id[k]; h.object_id = ph->object_id[k]; h.instance_id = ph->instance_id[k];
    return h;
}

/* Contract checks that hold for any hit record; NULL if fine. */
static const char *hit_problem(const Scene *sc, const RtaRay *ray, const RtaHit *h)
{
    const Inst *in;
    double len;
    if (h->instance_id == RTA_INVALID_ID) {
        if (h->prim_id != RTA_INVALID_ID || h->object_id != RTA_INVALID_ID)
            return "miss with a valid prim_id or object_id";
        if (!(isinf(h->t) && h->t > 0.0f))
            return "miss with t != INFINITY";
        return NULL;
    }
    in = find_inst(sc, h->instance_id);
    if (!in)
        return "unknown instance_id";
    if (h->object_id != in->obj)
        return "object_id is not the instance's object";
    if (h->prim_id >= in->mesh->nt)
        return "prim_id out of range";
    if (!(h->t > ray->tnear && h->t < ray->tfar))
        return "t outside (tnear, tfar)";
    len = sqrt((double)h->ng_x * h->ng_x + (double)h->ng_y * h->ng_y + (double)h->ng_z * h->ng_z);
    if (fabs(len - 1.0) > 1e-3)
        return "normal not normalized";
    return NULL;
}

/* ------------------------------------------------------------------- output */

static int write_ppm(const char *path, const unsigned char *rgb)
{
    FILE *f = fopen(path, "wb");
    int ok;
    if (!f) {
        fprintf(stderr, "%s: cannot create: %s\n", path, strerror(errno));
        return 0;
    }
    ok = fprintf(f, "P6\n%d %d\n255\n", WIDTH, HEIGHT) > 0 &&
         fwrite(rgb, 3, NPIX, f) == (size_t)NPIX;
    ok = (fclose(f) == 0) && ok;
    if (!ok)
        fprintf(stderr, "%s: write failed\n", path);
    return ok;
}

static unsigned char to_byte(double x)
{
    if (!(x > 0.0))
        return 0;
    x = sqrt(x); /* rough gamma, so that the ambient term is visible */
    return x >= 1.0 ? 255 : (unsigned char)(x * 255.0 + 0.5);
}

/* --------------------------------------------------------------------- main */

static RtaPacket g_packet, g_shadow_packet;
static RtaPacketHit g_packet_hit;
static uint8_t g_shadow_occ[RTA_PACKET_MAX];

int main(int argc, char **argv)
{
    const char *mesh_path = NULL, *out_path = "render.ppm", *problem;
    Scene sc;
    Mesh subject = { 0 }, torus = { 0 }, ground = { 0 };
    RtaObjectId ground_obj;
    Camera cam;
    double lo[3], hi[3], center[3], radius, light[3], view[3] = { 0.35, 0.45, 1.0 }, shadow_eps;
    double t_start, t_load = 0, t_build, t_packets, t_shadow = 0, t_single, t_bf, t0;
    RtaRay *rays = NULL, *srays = NULL;
    RtaHit *hits = NULL, *single = NULL, *shits = NULL;
    uint8_t *socc_packet = NULL, *socc_single = NULL, *lit = NULL;
    unsigned char *rgb = NULL;
    WTri *wtris = NULL;
    double *bf_rays = NULL;
    BfHit *bf = NULL;
    size_t ntri = 0, nshadow = 0, nhits = 0, nlit = 0, nsamples, k;
    size_t agree = 0, graze = 0, mismatch = 0, bad_struct = 0, diff_primary = 0, diff_shadow = 0,
           occ_vs_trace = 0, packet_overrun = 0;
    int px, py, tx, ty, c, status = 1;

    if (argc > 3 || (argc > 1 && (strcmp(argv[1], "-h") == 0 || strcmp(argv[1], "--help") == 0))) {
        fprintf(stderr, "usage: %s [mesh.off | --builtin] [out.ppm]\n", argv[0]);
        return argc > 3 ? 2 : 0;
    }
    if (argc > 1 && strcmp(argv[1], "--builtin") != 0)
        mesh_path = argv[1];
    if (argc > 2)
        out_path = argv[2];

    memset(&sc, 0, sizeof sc);
    t_start = now_sec();
    sc.ctx = rta_context_new(0);
    if (!sc.ctx) {
        fprintf(stderr, "error: rta_context_new: %s\n", rta_last_error(NULL));
        return 1;
    }

    /* ---- scene */
    if (mesh_path) {
        RtaObjectId obj;
        t0 = now_sec();
        if (!load_off(mesh_path, &subject))
            goto done;
        t_load = now_sec() - t0;
        if (!add_object(&sc, &subject, &obj) || !sc_load_identity(&sc) ||
            !sc_instantiate(&sc, obj, &subject, 0.85, 0.8, 0.7))
            goto done;
    } else if (!build_builtin(&sc, &subject, &torus)) {
        goto done;
    }
    scene_bounds(&sc, lo, hi);
    for (c = 0; c < 3; c++)
        center[c] = 0.5 * (lo[c] + hi[c]);
    radius = 0.5 * sqrt((hi[0] - lo[0]) * (hi[0] - lo[0]) + (hi[1] - lo[1]) * (hi[1] - lo[1]) +
                        (hi[2] - lo[2]) * (hi[2] - lo[2]));
    if (!(radius > 0.0) || !isfinite(radius)) {
        fprintf(stderr, "error: the scene has no extent\n");
        goto done;
    }
    /* Ground under the subject, scaled non-uniformly from a unit square. */
    if (!make_plane(&ground, 16) || !add_object(&sc, &ground, &ground_obj) || !sc_push(&sc) ||
        !sc_translate(&sc, (float)center[0], (float)lo[1], (float)center[2]) ||
        !sc_scale(&sc, (float)(3.0 * radius), 1.0f, (float)(3.0 * radius)) ||
        !sc_instantiate(&sc, ground_obj, &ground, 0.6, 0.6, 0.65) || !sc_pop(&sc))
        goto done;
    if (!lib_ok(sc.ctx, rta_end_frame(sc.ctx), "rta_end_frame"))
        goto done;
    t_build = now_sec() - t_start - t_load;

    /* ---- camera: the subject's bounding sphere fills a 40 degree view */
    normalize3(view);
    cam.tan_half = tan(20.0 * PI / 180.0);
    for (c = 0; c < 3; c++) {
        cam.eye[c] = center[c] + view[c] * radius / sin(20.0 * PI / 180.0) * 1.05;
        cam.fwd[c] = -view[c];
    }
    {
        double world_up[3] = { 0.0, 1.0, 0.0 };
        cross3(cam.right, cam.fwd, world_up);
        normalize3(cam.right);
        cross3(cam.up, cam.right, cam.fwd);
    }
    light[0] = center[0] + 2.0 * radius;
    light[1] = center[1] + 4.0 * radius;
    light[2] = center[2] + 2.5 * radius;
    /* Shadow rays end this far in front of the surface: well above float
     * rounding at the scene's scale, well below any visible detail. */
    shadow_eps = 1e-4 * radius;

    rays = malloc(NPIX * sizeof *rays);
    hits = malloc(NPIX * sizeof *hits);
    single = malloc(NPIX * sizeof *single);
    srays = malloc(NPIX * sizeof *srays);
    shits = malloc(NPIX * sizeof *shits);
    socc_packet = malloc(NPIX);
    socc_single = malloc(NPIX);
    lit = calloc(NPIX, 1);
    rgb = malloc(3 * (size_t)NPIX);
    if (!rays || !hits || !single || !srays || !shits || !socc_packet || !socc_single || !lit || !rgb) {
        fprintf(stderr, "error: out of memory for the image\n");
        goto done;
    }
    for (py = 0; py < HEIGHT; py++)
        for (px = 0; px < WIDTH; px++)
            camera_ray(&cam, px, py, &rays[py * WIDTH + px]);

    /* ---- render in 8x8 tiles: one primary packet, then one shadow packet */
    t_packets = 0.0;
    /* Entries past count must be left alone; sentinels detect writes there. */
    for (k = 0; k < RTA_PACKET_MAX; k++) {
        g_packet_hit.prim_id[k] = 0xDEADBEEFu;
        g_shadow_occ[k] = 0xAB;
    }
    for (ty = 0; ty < HEIGHT; ty += TILE)
        for (tx = 0; tx < WIDTH; tx += TILE) {
            uint32_t n = 0, ns = 0, j;
            uint32_t spix[TILE * TILE];
            for (py = ty; py < ty + TILE; py++)
                for (px = tx; px < tx + TILE; px++)
                    packet_set(&g_packet, n++, &rays[py * WIDTH + px]);
            g_packet.count = n;
            g_packet.flags = RTA_PACKET_COMMON_ORIGIN; /* pinhole camera */
            t0 = now_sec();
            if (!lib_ok(sc.ctx, rta_trace_packet(sc.ctx, &g_packet, &g_packet_hit), "rta_trace_packet"))
                goto done;
            t_packets += now_sec() - t0;
            for (j = n; j < RTA_PACKET_MAX; j++)
                packet_overrun += g_packet_hit.prim_id[j] != 0xDEADBEEFu;

            n = 0;
            for (py = ty; py < ty + TILE; py++)
                for (px = tx; px < tx + TILE; px++) {
                    size_t pix = (size_t)py * WIDTH + px;
                    const RtaRay *r = &rays[pix];
                    double p[3], nrm[3], d[3], l[3];
                    RtaHit *h = &hits[pix];
                    *h = packet_get(&g_packet_hit, n++);
                    if (h->instance_id == RTA_INVALID_ID)
                        continue;
                    d[0] = r->dir_x; d[1] = r->dir_y; d[2] = r->dir_z;
                    p[0] = r->org_x + (double)h->t * d[0];
                    p[1] = r->org_y + (double)h->t * d[1];
                    p[2] = r->org_z + (double)h->t * d[2];
                    nrm[0] = h->ng_x; nrm[1] = h->ng_y; nrm[2] = h->ng_z;
                    if (dot3(nrm, d) > 0.0) /* shade the side the camera sees */
                        for (c = 0; c < 3; c++)
                            nrm[c] = -nrm[c];
                    sub3(l, light, p);
                    if (dot3(nrm, l) <= 0.0)
                        continue; /* light behind the surface: unlit without a ray */
                    /* The ray runs from the light (a common origin for the
                     * whole packet) to just in front of the surface; t = 1
                     * is excluded, so the surface itself is never hit. */
                    for (c = 0; c < 3; c++)
                        p[c] += shadow_eps * nrm[c];
                    srays[nshadow].org_x = (float)light[0];
                    srays[nshadow].org_y = (float)light[1];
                    srays[nshadow].org_z = (float)light[2];
                    srays[nshadow].dir_x = (float)(p[0] - light[0]);
                    srays[nshadow].dir_y = (float)(p[1] - light[1]);
                    srays[nshadow].dir_z = (float)(p[2] - light[2]);
                    srays[nshadow].tnear = 0.0f;
                    srays[nshadow].tfar = 1.0f;
                    packet_set(&g_shadow_packet, ns, &srays[nshadow]);
                    spix[ns++] = (uint32_t)pix;
                    nshadow++;
                }
            if (ns == 0)
                continue; /* a packet must hold at least one ray */
            for (j = ns; j < RTA_PACKET_MAX; j++)
                g_shadow_occ[j] = 0xAB;
            g_shadow_packet.count = ns;
            g_shadow_packet.flags = RTA_PACKET_COMMON_ORIGIN;
            t0 = now_sec();
            if (!lib_ok(sc.ctx, rta_occluded_packet(sc.ctx, &g_shadow_packet, g_shadow_occ), "rta_occluded_packet"))
                goto done;
            t_shadow += now_sec() - t0;
            for (j = 0; j < ns; j++) {
                socc_packet[nshadow - ns + j] = g_shadow_occ[j];
                lit[spix[j]] = g_shadow_occ[j] == 0;
            }
            for (j = ns; j < RTA_PACKET_MAX; j++)
                packet_overrun += g_shadow_occ[j] != 0xAB;
        }

    /* ---- shade and write */
    for (k = 0; k < (size_t)NPIX; k++) {
        const RtaHit *h = &hits[k];
        const RtaRay *r = &rays[k];
        double col[3];
        if (h->instance_id == RTA_INVALID_ID) {
            double d[3] = { r->dir_x, r->dir_y, r->dir_z };
            double s;
            normalize3(d);
            s = 0.5 + 0.5 * d[1];
            col[0] = 0.35 + 0.3 * s; col[1] = 0.45 + 0.3 * s; col[2] = 0.6 + 0.35 * s;
        } else {
            const Inst *in = find_inst(&sc, h->instance_id);
            double shade = 0.15, p[3], l[3], n[3] = { h->ng_x, h->ng_y, h->ng_z };
            nhits++;
            if (lit[k]) {
                p[0] = r->org_x + (double)h->t * r->dir_x;
                p[1] = r->org_y + (double)h->t * r->dir_y;
                p[2] = r->org_z + (double)h->t * r->dir_z;
                sub3(l, light, p);
                normalize3(l);
                shade += 0.85 * fabs(dot3(n, l));
                nlit++;
            }
            for (c = 0; c < 3; c++)
                col[c] = (in ? in->color[c] : 1.0) * shade;
        }
        for (c = 0; c < 3; c++)
            rgb[3 * k + c] = to_byte(col[c]);
    }
    if (!write_ppm(out_path, rgb))
        goto done;

    /* ---- (b) packets against single rays, occlusion against closest hit */
    t0 = now_sec();
    if (!lib_ok(sc.ctx, rta_trace(sc.ctx, rays, single, NPIX, 0), "rta_trace(primary)"))
        goto done;
    t_single = now_sec() - t0;
    if (nshadow > 0 &&
        (!lib_ok(sc.ctx, rta_occluded(sc.ctx, srays, socc_single, nshadow, 0), "rta_occluded(shadow)") ||
         !lib_ok(sc.ctx, rta_trace(sc.ctx, srays, shits, nshadow, RTA_TRACE_COHERENT), "rta_trace(shadow)")))
        goto done;
    for (k = 0; k < (size_t)NPIX; k++) {
        if (single[k].prim_id != hits[k].prim_id || single[k].instance_id != hits[k].instance_id ||
            single[k].object_id != hits[k].object_id || memcmp(&single[k].t, &hits[k].t, sizeof(float)) != 0) {
            if (diff_primary++ < 5)
                fprintf(stderr, "packet/single differ at pixel %lu: prim %u/%u t %.9g/%.9g\n", (unsigned long)k,
                        (unsigned)hits[k].prim_id, (unsigned)single[k].prim_id, hits[k].t, single[k].t);
        }
        if ((problem = hit_problem(&sc, &rays[k], &hits[k])) != NULL && bad_struct++ < 5)
            fprintf(stderr, "pixel %lu: %s\n", (unsigned long)k, problem);
    }
    for (k = 0; k < nshadow; k++) {
        diff_shadow += socc_single[k] != socc_packet[k];
        occ_vs_trace += socc_single[k] != (shits[k].instance_id != RTA_INVALID_ID);
        if ((problem = hit_problem(&sc, &srays[k], &shits[k])) != NULL && bad_struct++ < 5)
            fprintf(stderr, "shadow ray %lu: %s\n", (unsigned long)k, problem);
    }

    /* ---- (a) brute force on a deterministic sample of primary rays */
    t0 = now_sec();
    wtris = world_triangles(&sc, &ntri);
    if (!wtris)
        goto done;
    nsamples = (size_t)(BF_BUDGET / (double)ntri);
    if (nsamples < BF_MIN_SAMPLES) nsamples = BF_MIN_SAMPLES;
    if (nsamples > BF_MAX_SAMPLES) nsamples = BF_MAX_SAMPLES;
    bf_rays = malloc(nsamples * 8 * sizeof *bf_rays);
    bf = malloc(nsamples * sizeof *bf);
    if (!bf_rays || !bf) {
        fprintf(stderr, "error: out of memory for the brute force\n");
        goto done;
    }
    for (k = 0; k < nsamples; k++) {
        const RtaRay *r = &rays[((uint32_t)k * 2654435761u) & (NPIX - 1)];
        double *d = bf_rays + 8 * k;
        d[0] = r->org_x; d[1] = r->org_y; d[2] = r->org_z;
        d[3] = r->dir_x; d[4] = r->dir_y; d[5] = r->dir_z;
        d[6] = r->tnear; d[7] = r->tfar;
    }
    brute_force(wtris, ntri, bf_rays, bf, nsamples);
    /*
     * Why exact agreement is not demanded at edges: the library intersects in
     * float (and possibly in instance space after an inverse transform), the
     * brute force in double in world space.  A ray passing within rounding
     * distance of an edge or vertex can land inside a triangle for one and
     * just outside for the other, so it may hit a neighbour, something
     * behind, or nothing.  Such a ray is a graze: every hit the two disagree
     * about lies within BARY_EPS of an edge.  Grazes are counted and allowed
     * only rarely; any other difference is a real mismatch.
     */
    for (k = 0; k < nsamples; k++) {
        uint32_t pix = ((uint32_t)k * 2654435761u) & (NPIX - 1);
        const RtaHit *h = &hits[pix];
        const BfHit *b = &bf[k];
        const Inst *in = h->instance_id == RTA_INVALID_ID ? NULL : find_inst(&sc, h->instance_id);
        size_t lib_tri = in && h->prim_id < in->mesh->nt ? in->first_tri + h->prim_id : SIZE_MAX;
        int ok = 0, grazed = 0;
        if (!in && b->tri == SIZE_MAX) {
            ok = 1;
        } else if (in && b->tri != SIZE_MAX) {
            if (lib_tri == b->tri) {
                const WTri *tr = &wtris[b->tri];
                double n[3], ln[3] = { h->ng_x, h->ng_y, h->ng_z };
                cross3(n, tr->e1, tr->e2);
                normalize3(n);
                ok = rel_close(h->t, b->t, T_REL_TOL) && fabs(h->u - b->u) <= UV_TOL &&
                     fabs(h->v - b->v) <= UV_TOL && dot3(n, ln) >= 0.999;
                if (!ok) {
                    fprintf(stderr, "sample %lu (pixel %u): same triangle, different attributes: "
                            "t %.7g/%.7g u %.5f/%.5f v %.5f/%.5f normal dot %.5f\n", (unsigned long)k, pix,
                            h->t, b->t, h->u, b->u, h->v, b->v, dot3(n, ln));
                    mismatch++;
                    continue;
                }
            } else {
                ok = rel_close(h->t, b->t, T_REL_TOL); /* tie, e.g. at a shared edge */
            }
        }
        if (!ok) {
            if (!in) {
                grazed = isinf(b->robust_t);
            } else if (lib_tri != SIZE_MAX) {
                double t, u, v;
                grazed = h->t >= b->loose_t * (1.0 - T_REL_TOL) &&
                         (isinf(b->robust_t) || h->t <= b->robust_t * (1.0 + T_REL_TOL)) &&
                         mt_raw(&wtris[lib_tri], bf_rays + 8 * k, &t, &u, &v) && rel_close(h->t, t, T_REL_TOL) &&
                         u >= -BARY_EPS && v >= -BARY_EPS && u + v <= 1.0 + BARY_EPS;
            }
        }
        if (ok) {
            agree++;
        } else if (grazed) {
            graze++;
        } else {
            if (mismatch++ < 10)
                fprintf(stderr, "sample %lu (pixel %u): library instance %u prim %u t %.7g, brute force "
                        "triangle %ld t %.7g (loose %.7g, robust %.7g)\n", (unsigned long)k, pix,
                        (unsigned)h->instance_id, (unsigned)h->prim_id, h->t,
                        b->tri == SIZE_MAX ? -1L : (long)b->tri, b->t, b->loose_t, b->robust_t);
        }
    }
    t_bf = now_sec() - t0;

    printf("render: %s, %lu triangles in %d instances -> %s\n", mesh_path ? mesh_path : "built-in scene",
           (unsigned long)ntri, sc.ninst, out_path);
    printf("time: load %.0f ms, build %.0f ms, primary packets %.1f ms (%.2f Mrays/s), shadow packets %.1f ms "
           "(%.2f Mrays/s), single-ray pass %.1f ms, brute force %.0f ms\n",
           1e3 * t_load, 1e3 * t_build, 1e3 * t_packets, NPIX / t_packets * 1e-6, 1e3 * t_shadow,
           t_shadow > 0 ? (double)nshadow / t_shadow * 1e-6 : 0.0, 1e3 * t_single, 1e3 * t_bf);
    printf("summary: rays %d, hits %lu (%.1f%%), shadow rays %lu (lit %lu), brute force %lu/%lu agree "
           "(%lu grazing, %lu mismatched), packet==single: %lu primary and %lu shadow differences, "
           "total %.2f s\n",
           NPIX, (unsigned long)nhits, 100.0 * (double)nhits / NPIX, (unsigned long)nshadow, (unsigned long)nlit,
           (unsigned long)agree, (unsigned long)nsamples, (unsigned long)graze, (unsigned long)mismatch,
           (unsigned long)diff_primary, (unsigned long)diff_shadow, now_sec() - t_start);

    status = 0;
    if (mismatch > 0 || graze * 1000 > nsamples) {
        fprintf(stderr, "FAIL: brute force disagrees (%lu mismatched, %lu grazing of %lu samples)\n",
                (unsigned long)mismatch, (unsigned long)graze, (unsigned long)nsamples);
        status = 1;
    }
    if (diff_primary > 0 || diff_shadow > 0) {
        fprintf(stderr, "FAIL: packet and single-ray results differ\n");
        status = 1;
    }
    if (occ_vs_trace > 0) {
        fprintf(stderr, "FAIL: %lu shadow rays where rta_occluded disagrees with rta_trace\n",
                (unsigned long)occ_vs_trace);
        status = 1;
    }
    if (bad_struct > 0 || packet_overrun > 0) {
        fprintf(stderr, "FAIL: %lu malformed hit records, %lu packet entries past count written\n",
                (unsigned long)bad_struct, (unsigned long)packet_overrun);
        status = 1;
    }
    /* The camera frames the subject, so it must cover a fair part of the image. */
    if (nhits * 100 < (size_t)NPIX) {
        fprintf(stderr, "FAIL: only %lu pixels hit\n", (unsigned long)nhits);
        status = 1;
    }
    if (status == 0)
        printf("render: all checks passed\n");

done:
    rta_context_free(sc.ctx);
    mesh_free(&subject);
    mesh_free(&torus);
    mesh_free(&ground);
    free(rays); free(hits); free(single); free(srays); free(shits);
    free(socc_packet); free(socc_single); free(lit); free(rgb);
    free(wtris); free(bf_rays); free(bf);
    return status;
}
