/*
 * animate.c - an animated scene: cubes orbiting and spinning (instances of
 * one object, moved with rta_set_transform) above a waving grid (a
 * deformable object whose vertices change every frame).
 *
 * Prints per frame the time for the edits plus rta_end_frame, the time to
 * trace 256x256 primary rays with rta_trace, and the hit count.  Each frame
 * also fires probe rays whose answers are known analytically, both before
 * rta_end_frame (they must still see the previous frame) and after it.
 * Exits non-zero if any probe disagrees.
 */
#if !defined(_WIN32) && !defined(_POSIX_C_SOURCE)
#define _POSIX_C_SOURCE 199309L /* clock_gettime: C99 alone has no wall clock */
#endif
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "rtanim.h"

#define PI 3.14159265358979323846
#define FRAMES 30
#define RES 256

#define N_CUBES 6
#define RING_R 2.2    /* orbit radius of the cube centres */
#define CUBE_Y 0.9    /* height of the cube centres */
#define CUBE_S 0.3    /* half edge of a cube */

#define GRID_N 128    /* cells per side */
#define GRID_HALF 4.0 /* grid covers [-4, 4]^2 in x and z */
#define GRID_H (2.0 * GRID_HALF / GRID_N) /* 1/16: grid x, z are exact floats */
#define GRID_NV ((GRID_N + 1) * (GRID_N + 1))
#define GRID_NT (2 * GRID_N * GRID_N)
#define GRID_Y (-0.5) /* the grid instance is moved down by this */
#define WAVE_A 0.25

#define PROBE_TOP 10.0 /* probes start here and point straight down */
#define T_TOL 1e-4
/* The grid is piecewise linear; between vertices it departs from the wave
 * by at most about h^2/8 * |curvature| < 0.002 here. */
#define WAVE_TOL 0.005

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
#define CHECK(ctx, call)                 \
    do {                                 \
        if (!lib_ok((ctx), (call), #call)) \
            goto done;                   \
    } while (0)

/* ----------------------------------------------------------------- matrices */
/* 3x4 row-major affine, as the library takes them. */

static void mat_identity(double m[12])
{
    memset(m, 0, 12 * sizeof m[0]);
    m[0] = m[5] = m[10] = 1.0;
}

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

static void mat_rot_y(double m[12], double deg)
{
    double c = cos(deg * PI / 180.0), s = sin(deg * PI / 180.0);
    mat_identity(m);
    m[0] = c;  m[2] = s;
    m[8] = -s; m[10] = c;
}

static void mat_point(const double m[12], const double p[3], double out[3])
{
    int i;
    for (i = 0; i < 3; i++)
        out[i] = m[i * 4] * p[0] + m[i * 4 + 1] * p[1] + m[i * 4 + 2] * p[2] + m[i * 4 + 3];
}

/* ---------------------------------------------------------------- animation */

static double orbit_deg(int k, int frame) { return 360.0 * k / N_CUBES + 12.0 * frame; }
static double spin_deg(int k, int frame) { return 17.0 * k + 36.0 * frame; }

/* Cube k at a frame: Ry(orbit) * T(RING_R, CUBE_Y, 0) * Ry(spin) * S(CUBE_S),
 * the same product the matrix stack builds at setup. */
static void cube_matrix(int k, int frame, double m[12])
{
    double t[12];
    mat_rot_y(m, orbit_deg(k, frame));
    mat_identity(t);
    t[3] = RING_R; t[7] = CUBE_Y;
    mat_mul(m, m, t);
    mat_rot_y(t, spin_deg(k, frame));
    mat_mul(m, m, t);
    mat_identity(t);
    t[0] = t[5] = t[10] = CUBE_S;
    mat_mul(m, m, t);
}

static double wave(double x, double z, int frame)
{
    double ph = 2.0 * PI * frame / FRAMES; /* one period over the animation */
    return WAVE_A * sin(1.7 * x + ph) * cos(1.3 * z - ph);
}

static double grid_coord(int i) { return -GRID_HALF + i * GRID_H; }

static void grid_vertices(float *xyz, int frame)
{
    int i, j;
    for (j = 0; j <= GRID_N; j++)
        for (i = 0; i <= GRID_N; i++) {
            float *v = xyz + 3 * (j * (GRID_N + 1) + i);
            v[0] = (float)grid_coord(i);
            v[1] = (float)wave(grid_coord(i), grid_coord(j), frame);
            v[2] = (float)grid_coord(j);
        }
}

/* Cell (i, j) holds triangles 2c and 2c+1, c = j*GRID_N + i, split along
 * the diagonal from (i+1, j) to (i, j+1); both face +y. */
static void grid_indices(uint32_t *idx)
{
    uint32_t i, j, t = 0;
    for (j = 0; j < GRID_N; j++)
        for (i = 0; i < GRID_N; i++) {
            uint32_t a = j * (GRID_N + 1) + i, b = a + 1, c = a + GRID_N + 1, d = c + 1;
            idx[t++] = a; idx[t++] = c; idx[t++] = b;
            idx[t++] = b; idx[t++] = c; idx[t++] = d;
        }
}

/* Cube [-1,1]^3, outward winding; prims 0 and 1 are the top face, prim 1
 * being the half with z < x. */
static const float cube_xyz[24] = {
    -1, -1, -1,  1, -1, -1,  -1, 1, -1,  1, 1, -1,
    -1, -1,  1,  1, -1,  1,  -1, 1,  1,  1, 1,  1,
};
static const uint32_t cube_idx[36] = {
    2, 6, 7,  2, 7, 3, /* +y */
    0, 5, 4,  0, 1, 5, /* -y */
    1, 3, 7,  1, 7, 5, /* +x */
    0, 4, 6,  0, 6, 2, /* -x */
    4, 5, 7,  4, 7, 6, /* +z */
    0, 2, 3,  0, 3, 1, /* -z */
};
static const double cube_probe_local[3] = { 0.31, 1.0, -0.17 }; /* on prim 1, off its edges */

/* ------------------------------------------------------------------- probes */

typedef struct {
    RtaObjectId cube_obj, grid_obj;
    RtaInstanceId cube[N_CUBES], grid;
} Ids;

/* What the scene looks like in one frame, as the program defined it. */
typedef struct {
    int frame;
    double cube[N_CUBES][12];
    const float *grid; /* object-space grid vertices */
} State;

/* Grid probes, given as a cell and a position inside it so that none lies
 * on an edge; all are well away from the cubes' orbit band. */
static const struct { int i, j; double fx, fz; } grid_probe[] = {
    { 70, 58, 0.30, 0.45 }, { 50, 75, 0.62, 0.21 }, { 118, 60, 0.15, 0.70 },
    { 20, 16, 0.80, 0.55 }, { 76, 120, 0.55, 0.90 },
};
#define N_GRID_PROBES (int)(sizeof grid_probe / sizeof grid_probe[0])
#define N_PROBES (N_CUBES + N_GRID_PROBES + 1)

static void down_ray(RtaRay *r, double x, double z)
{
    r->org_x = (float)x; r->org_y = (float)PROBE_TOP; r->org_z = (float)z;
    r->dir_x = 0.0f; r->dir_y = -1.0f; r->dir_z = 0.0f;
    r->tnear = 0.0f; r->tfar = INFINITY;
}

static int fail_probe(const char *when, const State *s, const char *what, int k, const RtaHit *h)
{
    fprintf(stderr, "FAIL frame %d (%s): %s, probe %d: got t=%.7g u=%.5f v=%.5f prim=%u object=%u "
            "instance=%u normal=(%.4f, %.4f, %.4f)\n", s->frame, when, what, k, h->t, h->u, h->v,
            (unsigned)h->prim_id, (unsigned)h->object_id, (unsigned)h->instance_id, h->ng_x, h->ng_y, h->ng_z);
    return 1;
}

/* Traces the probes and compares with state s; returns the failure count,
 * or -1 if a call failed. */
static int run_probes(const RtaContext *ctx, const Ids *ids, const State *s, const char *when)
{
    RtaRay rays[N_PROBES], orays[2 * N_CUBES];
    RtaHit hits[N_PROBES];
    double expect_t[N_CUBES];
    uint8_t occ[2 * N_CUBES];
    int k, n = 0, fails = 0;

    /* Down onto each cube's top: t from the cube's height, ids of that instance. */
    for (k = 0; k < N_CUBES; k++) {
        double w[3];
        mat_point(s->cube[k], cube_probe_local, w);
        down_ray(&rays[n++], w[0], w[2]);
        expect_t[k] = PROBE_TOP - w[1];
        /* The same ray as a segment ending just short of / just past the top. */
        orays[2 * k] = orays[2 * k + 1] = rays[n - 1];
        orays[2 * k].tfar = (float)(expect_t[k] - 1e-3);
        orays[2 * k + 1].tfar = (float)(expect_t[k] + 1e-3);
    }
    for (k = 0; k < N_GRID_PROBES; k++)
        down_ray(&rays[n++], grid_coord(grid_probe[k].i) + grid_probe[k].fx * GRID_H,
                 grid_coord(grid_probe[k].j) + grid_probe[k].fz * GRID_H);
    /* Up from above everything: a miss. */
    down_ray(&rays[n], 0.0, 0.0);
    rays[n++].dir_y = 1.0f;

    if (!lib_ok(ctx, rta_trace(ctx, rays, hits, N_PROBES, 0), "rta_trace(probes)") ||
        !lib_ok(ctx, rta_occluded(ctx, orays, occ, 2 * N_CUBES, 0), "rta_occluded(probes)"))
        return -1;

    for (k = 0; k < N_CUBES; k++) {
        const RtaHit *h = &hits[k];
        if (h->instance_id != ids->cube[k] || h->object_id != ids->cube_obj || h->prim_id != 1)
            fails += fail_probe(when, s, "cube: wrong instance, object or prim", k, h);
        else if (fabs(h->t - expect_t[k]) > T_TOL || h->ng_y < 0.9999f)
            fails += fail_probe(when, s, "cube: wrong t or normal", k, h);
        if (occ[2 * k] != 0 || occ[2 * k + 1] != 1) {
            fprintf(stderr, "FAIL frame %d (%s): cube probe %d occlusion short/past = %d/%d, expected 0/1\n",
                    s->frame, when, k, occ[2 * k], occ[2 * k + 1]);
            fails++;
        }
    }
    for (k = 0; k < N_GRID_PROBES; k++) {
        const RtaHit *h = &hits[N_CUBES + k];
        int i = grid_probe[k].i, j = grid_probe[k].j;
        /* Position inside the cell from the float ray actually sent. */
        double fx = (rays[N_CUBES + k].org_x - grid_coord(i)) / GRID_H;
        double fz = (rays[N_CUBES + k].org_z - grid_coord(j)) / GRID_H;
        const float *a = s->grid + 3 * (j * (GRID_N + 1) + i), *b = a + 3;
        const float *c = a + 3 * (GRID_N + 1), *d = c + 3;
        const float *p0, *p1, *p2;
        double y, u, v, e1[3], e2[3], nrm[3], len, x = rays[N_CUBES + k].org_x, z = rays[N_CUBES + k].org_z;
        uint32_t prim = 2u * (uint32_t)(j * GRID_N + i);
        int m;
        if (fx + fz < 1.0) { /* triangle (a, c, b): hit = (1-u-v)a + u c + v b */
            u = fz; v = fx; p0 = a; p1 = c; p2 = b;
        } else {             /* triangle (b, c, d) */
            u = 1.0 - fx; v = fx + fz - 1.0; p0 = b; p1 = c; p2 = d; prim++;
        }
        y = (1.0 - u - v) * p0[1] + u * p1[1] + v * p2[1];
        for (m = 0; m < 3; m++) {
            e1[m] = (double)p1[m] - p0[m];
            e2[m] = (double)p2[m] - p0[m];
        }
        nrm[0] = e1[1] * e2[2] - e1[2] * e2[1];
        nrm[1] = e1[2] * e2[0] - e1[0] * e2[2];
        nrm[2] = e1[0] * e2[1] - e1[1] * e2[0];
        len = sqrt(nrm[0] * nrm[0] + nrm[1] * nrm[1] + nrm[2] * nrm[2]);
        if (h->instance_id != ids->grid || h->object_id != ids->grid_obj || h->prim_id != prim)
            fails += fail_probe(when, s, "grid: wrong instance, object or prim", k, h);
        else if (fabs(h->t - (PROBE_TOP - GRID_Y - y)) > T_TOL || fabs(h->u - u) > 1e-3 ||
                 fabs(h->v - v) > 1e-3 || (h->ng_x * nrm[0] + h->ng_y * nrm[1] + h->ng_z * nrm[2]) / len < 0.9999)
            fails += fail_probe(when, s, "grid: hit differs from the triangle's plane", k, h);
        else if (fabs((PROBE_TOP - h->t) - (GRID_Y + wave(x, z, s->frame))) > WAVE_TOL)
            fails += fail_probe(when, s, "grid: height far from the wave function", k, h);
    }
    {
        const RtaHit *h = &hits[N_PROBES - 1];
        if (h->instance_id != RTA_INVALID_ID || h->object_id != RTA_INVALID_ID ||
            h->prim_id != RTA_INVALID_ID || !isinf(h->t))
            fails += fail_probe(when, s, "upward ray must miss", 0, h);
    }
    return fails;
}

/* --------------------------------------------------------------------- main */

int main(void)
{
    RtaContext *ctx;
    Ids ids;
    State committed, pending;
    float *grid_a = NULL, *grid_b = NULL;
    uint32_t *grid_idx = NULL;
    RtaRay *rays = NULL;
    RtaHit *hits = NULL;
    double t0, t1, t_setup, sum_update = 0.0, sum_trace = 0.0;
    int k, frame, px, py, r, fails = 0, probes = 0, status = 1;

    ctx = rta_context_new(0);
    if (!ctx) {
        fprintf(stderr, "error: rta_context_new: %s\n", rta_last_error(NULL));
        return 1;
    }
    grid_a = malloc(3 * GRID_NV * sizeof(float));
    grid_b = malloc(3 * GRID_NV * sizeof(float));
    grid_idx = malloc(3 * GRID_NT * sizeof(uint32_t));
    rays = malloc(RES * RES * sizeof *rays);
    hits = malloc(RES * RES * sizeof *hits);
    if (!grid_a || !grid_b || !grid_idx || !rays || !hits) {
        fprintf(stderr, "error: out of memory\n");
        goto done;
    }

    /* ---- setup: objects, then instances placed with the matrix stack */
    t0 = now_sec();
    CHECK(ctx, rta_begin_object(ctx, RTA_ACCEL_AUTO, RTA_MOTION_STATIC, &ids.cube_obj));
    CHECK(ctx, rta_push_triangles(ctx, cube_xyz, 8, cube_idx, 12));
    CHECK(ctx, rta_end_object(ctx));
    grid_vertices(grid_a, 0);
    grid_indices(grid_idx);
    /* Deformable: the structure is refitted, not rebuilt, when vertices move. */
    CHECK(ctx, rta_begin_object(ctx, RTA_ACCEL_AUTO, RTA_MOTION_DEFORMABLE, &ids.grid_obj));
    CHECK(ctx, rta_push_triangles(ctx, grid_a, GRID_NV, grid_idx, GRID_NT));
    CHECK(ctx, rta_end_object(ctx));

    CHECK(ctx, rta_load_identity(ctx));
    for (k = 0; k < N_CUBES; k++) {
        CHECK(ctx, rta_push_matrix(ctx));
        CHECK(ctx, rta_rotate(ctx, (float)orbit_deg(k, 0), 0.0f, 1.0f, 0.0f));
        CHECK(ctx, rta_translate(ctx, (float)RING_R, (float)CUBE_Y, 0.0f));
        CHECK(ctx, rta_rotate(ctx, (float)spin_deg(k, 0), 0.0f, 1.0f, 0.0f));
        CHECK(ctx, rta_scale(ctx, (float)CUBE_S, (float)CUBE_S, (float)CUBE_S));
        CHECK(ctx, rta_instantiate(ctx, ids.cube_obj, &ids.cube[k]));
        CHECK(ctx, rta_pop_matrix(ctx));
    }
    CHECK(ctx, rta_push_matrix(ctx));
    CHECK(ctx, rta_translate(ctx, 0.0f, (float)GRID_Y, 0.0f));
    CHECK(ctx, rta_instantiate(ctx, ids.grid_obj, &ids.grid));
    CHECK(ctx, rta_pop_matrix(ctx));
    CHECK(ctx, rta_end_frame(ctx));
    t_setup = now_sec() - t0;

    /* Contract: vertex updates are refused for static objects and for a
     * vertex count other than the object's. */
    if (rta_update_vertices(ctx, ids.cube_obj, cube_xyz, 8) == RTA_OK) {
        fprintf(stderr, "FAIL: rta_update_vertices accepted a STATIC object\n");
        fails++;
    }
    if (rta_update_vertices(ctx, ids.grid_obj, grid_a, GRID_NV - 1) == RTA_OK) {
        fprintf(stderr, "FAIL: rta_update_vertices accepted a wrong vertex count\n");
        fails++;
    }

    committed.frame = 0;
    committed.grid = grid_a;
    for (k = 0; k < N_CUBES; k++)
        cube_matrix(k, 0, committed.cube[k]);
    /* Frame 0 checks that the stack built the same matrices as cube_matrix. */
    if ((r = run_probes(ctx, &ids, &committed, "after setup")) < 0)
        goto done;
    fails += r;
    probes += N_PROBES;

    /* One camera for all frames, looking down at the grid's centre. */
    for (py = 0; py < RES; py++)
        for (px = 0; px < RES; px++) {
            RtaRay *ray = &rays[py * RES + px];
            double th = tan(22.5 * PI / 180.0);
            double sx = ((px + 0.5) / RES * 2.0 - 1.0) * th, sy = (1.0 - (py + 0.5) / RES * 2.0) * th;
            /* forward (0, -0.53, -0.85), right (1, 0, 0), up (0, 0.85, -0.53) */
            ray->org_x = 0.0f; ray->org_y = 5.0f; ray->org_z = 8.0f;
            ray->dir_x = (float)sx;
            ray->dir_y = (float)(-0.53 + 0.85 * sy);
            ray->dir_z = (float)(-0.85 - 0.53 * sy);
            ray->tnear = 0.0f; ray->tfar = INFINITY;
        }

    printf("setup %.2f ms: %d cube instances (12 triangles), grid %d triangles (deformable)\n", 1e3 * t_setup,
           N_CUBES, GRID_NT);
    printf("%5s %10s %10s %9s %7s\n", "frame", "update_ms", "trace_ms", "Mrays/s", "hits");
    for (frame = 1; frame <= FRAMES; frame++) {
        double t_update, t_trace;
        size_t i, nhit = 0;
        float m[12];
        pending.frame = frame;
        pending.grid = committed.grid == grid_a ? grid_b : grid_a;
        grid_vertices((float *)pending.grid, frame); /* content only, not timed */
        for (k = 0; k < N_CUBES; k++)
            cube_matrix(k, frame, pending.cube[k]);

        t0 = now_sec();
        for (k = 0; k < N_CUBES; k++) {
            for (i = 0; i < 12; i++)
                m[i] = (float)pending.cube[k][i];
            CHECK(ctx, rta_set_transform(ctx, ids.cube[k], m));
        }
        CHECK(ctx, rta_update_vertices(ctx, ids.grid_obj, pending.grid, GRID_NV));
        t_update = now_sec() - t0;

        /* Edits are not visible until rta_end_frame commits them. */
        if ((r = run_probes(ctx, &ids, &committed, "before end_frame")) < 0)
            goto done;
        fails += r;

        t0 = now_sec();
        CHECK(ctx, rta_end_frame(ctx));
        t1 = now_sec();
        t_update += t1 - t0;
        committed = pending;

        if ((r = run_probes(ctx, &ids, &committed, "after end_frame")) < 0)
            goto done;
        fails += r;
        probes += 2 * N_PROBES;

        t0 = now_sec();
        CHECK(ctx, rta_trace(ctx, rays, hits, (size_t)RES * RES, RTA_TRACE_COHERENT));
        t_trace = now_sec() - t0;
        for (i = 0; i < (size_t)RES * RES; i++)
            nhit += hits[i].instance_id != RTA_INVALID_ID;
        if (nhit == 0) {
            fprintf(stderr, "FAIL frame %d: no primary ray hit\n", frame);
            fails++;
        }
        sum_update += t_update;
        sum_trace += t_trace;
        printf("%5d %10.3f %10.3f %9.2f %7lu\n", frame, 1e3 * t_update, 1e3 * t_trace,
               RES * RES / t_trace * 1e-6, (unsigned long)nhit);
    }
    printf("animate: %d frames, mean update %.3f ms, mean trace %.3f ms (%.2f Mrays/s), %d probe rays, "
           "%d failures\n", FRAMES, 1e3 * sum_update / FRAMES, 1e3 * sum_trace / FRAMES,
           RES * RES * FRAMES / sum_trace * 1e-6, probes, fails);
    status = fails ? 1 : 0;

done:
    rta_context_free(ctx);
    free(grid_a);
    free(grid_b);
    free(grid_idx);
    free(rays);
    free(hits);
    return status;
}
