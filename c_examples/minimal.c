/*
 * minimal.c - the smallest complete use of librtanim.
 *
 * Builds one triangle, places it with the matrix stack, traces one ray,
 * prints the hit and compares it with values computed by hand.  Also shows
 * how errors are reported.  Exits non-zero if anything disagrees.
 */
#include <math.h>
#include <stdio.h>

#include "rtanim.h"

static int failures = 0;

/* Report a failed expectation without stopping, so one run shows all problems. */
static void expect(int ok, const char *what)
{
    if (!ok) {
        fprintf(stderr, "FAIL: %s\n", what);
        failures++;
    }
}

static int near(float a, float b, float tol) { return fabsf(a - b) <= tol; }

/* Stop on a call that must succeed: later steps would only report noise. */
static int ok(const RtaContext *ctx, RtaStatus st, const char *call)
{
    if (st == RTA_OK)
        return 1;
    fprintf(stderr, "FAIL: %s returned %d: %s\n", call, (int)st, rta_last_error(ctx));
    failures++;
    return 0;
}
#define CHECK(ctx, call)                \
    do {                                \
        if (!ok((ctx), (call), #call))  \
            goto done;                  \
    } while (0)

int main(void)
{
    /* Triangle in the z = 0 plane; its normal (v1-v0)x(v2-v0) is +z. */
    static const float xyz[9] = { 0.0f, 0.0f, 0.0f,  1.0f, 0.0f, 0.0f,  0.0f, 1.0f, 0.0f };
    static const uint32_t tri[3] = { 0, 1, 2 };
    RtaObjectId obj = RTA_INVALID_ID;
    RtaInstanceId inst = RTA_INVALID_ID;
    RtaRay ray;
    RtaHit hit;
    uint8_t occ = 2;
    RtaStatus st;
    const char *msg;

    RtaContext *ctx = rta_context_new(0);
    if (!ctx) {
        fprintf(stderr, "FAIL: rta_context_new: %s\n", rta_last_error(NULL));
        return 1;
    }

    /* Error handling: pushing geometry outside begin/end_object is a misuse
     * that must be refused with a status and an explanatory message. */
    st = rta_push_triangles(ctx, xyz, 3, tri, 1);
    msg = rta_last_error(ctx);
    printf("push outside object -> status %d, \"%s\"\n", (int)st, msg ? msg : "(null)");
    expect(st != RTA_OK, "rta_push_triangles outside an object must fail");
    expect(msg != NULL && msg[0] != '\0', "rta_last_error must explain the failure");

    /* A call without a context has nowhere to store its message except the
     * context-less slot, read with rta_last_error(NULL). */
    st = rta_end_frame(NULL);
    msg = rta_last_error(NULL);
    expect(st != RTA_OK, "rta_end_frame(NULL) must fail");
    expect(msg != NULL && msg[0] != '\0', "rta_last_error(NULL) must explain it");

    CHECK(ctx, rta_begin_object(ctx, RTA_ACCEL_AUTO, RTA_MOTION_STATIC, &obj));
    CHECK(ctx, rta_push_triangles(ctx, xyz, 3, tri, 1));
    CHECK(ctx, rta_end_object(ctx));

    /* Move the instance to z = -3 so the matrix stack takes part. */
    CHECK(ctx, rta_load_identity(ctx));
    CHECK(ctx, rta_translate(ctx, 0.0f, 0.0f, -3.0f));
    CHECK(ctx, rta_instantiate(ctx, obj, &inst));
    CHECK(ctx, rta_end_frame(ctx));

    /* Aim at object point (0.25, 0.5, 0) = 0.25*v1 + 0.5*v2 from z = 1 with a
     * direction of length 2: expect t = 4 / 2 = 2, u = 0.25, v = 0.5. */
    ray.org_x = 0.25f; ray.org_y = 0.5f; ray.org_z = 1.0f;
    ray.dir_x = 0.0f;  ray.dir_y = 0.0f; ray.dir_z = -2.0f;
    ray.tnear = 0.0f;  ray.tfar = INFINITY;
    CHECK(ctx, rta_trace(ctx, &ray, &hit, 1, 0));
    printf("hit: t=%g u=%g v=%g prim=%u object=%u instance=%u normal=(%g, %g, %g)\n",
           hit.t, hit.u, hit.v, (unsigned)hit.prim_id, (unsigned)hit.object_id,
           (unsigned)hit.instance_id, hit.ng_x, hit.ng_y, hit.ng_z);
    expect(near(hit.t, 2.0f, 1e-5f), "t == 2");
    expect(near(hit.u, 0.25f, 1e-5f), "u == 0.25");
    expect(near(hit.v, 0.5f, 1e-5f), "v == 0.5");
    expect(hit.prim_id == 0, "prim_id == 0");
    expect(hit.object_id == obj, "object_id is the object's id");
    expect(hit.instance_id == inst, "instance_id is the instance's id");
    expect(near(hit.ng_x, 0.0f, 1e-5f) && near(hit.ng_y, 0.0f, 1e-5f) && near(hit.ng_z, 1.0f, 1e-5f),
           "normal == (0, 0, 1)");

    /* The same ray, stopped before the triangle (tfar < 2): no occlusion. */
    ray.tfar = 1.9f;
    CHECK(ctx, rta_occluded(ctx, &ray, &occ, 1, 0));
    expect(occ == 0, "segment ending before the triangle is not occluded");
    ray.tfar = 2.1f;
    CHECK(ctx, rta_occluded(ctx, &ray, &occ, 1, 0));
    expect(occ == 1, "segment crossing the triangle is occluded");

    /* A ray beside the triangle misses: invalid ids and t = INFINITY. */
    ray.org_x = 0.75f; ray.org_y = 0.75f; ray.tfar = INFINITY;
    CHECK(ctx, rta_trace(ctx, &ray, &hit, 1, 0));
    expect(hit.instance_id == RTA_INVALID_ID && hit.prim_id == RTA_INVALID_ID &&
               hit.object_id == RTA_INVALID_ID && isinf(hit.t) && hit.t > 0.0f,
           "miss reports invalid ids and t = INFINITY");

    /* Flag bits the library does not know must be refused, not ignored. */
    st = rta_trace(ctx, &ray, &hit, 1, 0x80000000u);
    expect(st == RTA_ERROR_INVALID_ARGUMENT, "unknown trace flag gives RTA_ERROR_INVALID_ARGUMENT");

done:
    rta_context_free(ctx);
    if (failures) {
        fprintf(stderr, "minimal: %d check(s) failed\n", failures);
        return 1;
    }
    printf("minimal: all checks passed\n");
    return 0;
}
