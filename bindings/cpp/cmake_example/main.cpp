// A unit cube of 12 triangles, instanced twice with the matrix stack, traced with a 16x16
// camera packet and single rays; errors arrive as rtanim::Error. Exits non-zero on a mismatch.
#include <rtanim.hpp>

#include <array>
#include <cmath>
#include <cstdio>
#include <limits>
#include <vector>

int main() {
    try {
        rtanim::Context ctx;  // one build thread per core
        std::printf("rtanim %s\n", rtanim::version().c_str());

        const std::vector<std::array<float, 3>> corners = {
            {0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}, {0, 0, 1}, {1, 0, 1}, {1, 1, 1}, {0, 1, 1}};
        const std::vector<std::array<uint32_t, 3>> faces = {
            {0, 2, 1}, {0, 3, 2}, {4, 5, 6}, {4, 6, 7}, {0, 1, 5}, {0, 5, 4},
            {1, 2, 6}, {1, 6, 5}, {2, 3, 7}, {2, 7, 6}, {3, 0, 4}, {3, 4, 7}};
        const rtanim::ObjectId cube = ctx.add_mesh(corners, faces);

        ctx.load_identity();
        rtanim::InstanceId left, right;
        {
            rtanim::MatrixScope scope(ctx);  // pops when the block ends
            ctx.translate(-2.5f, -0.5f, -0.5f);
            left = ctx.instantiate(cube);
        }
        {
            rtanim::MatrixScope scope(ctx);
            ctx.translate(2.0f, 0.0f, 0.0f);
            ctx.rotate(45.0f, 0.0f, 0.0f, 1.0f);
            ctx.scale(0.5f, 0.5f, 0.5f);
            right = ctx.instantiate(cube);
        }
        ctx.end_frame();

        // Single rays straight down -z onto each cube's top face, at z = 0.5 for both.
        const float inf = std::numeric_limits<float>::infinity();
        const std::vector<RtaRay> rays = {
            {-2.0f, 0.0f, 5.0f, 0.0f, 0.0f, 0.0f, -1.0f, inf},  // left cube, top at z = 0.5
            {2.0f, 0.2f, 5.0f, 0.0f, 0.0f, 0.0f, -1.0f, inf},   // right cube, top at z = 0.5
            {0.0f, 0.0f, 5.0f, 0.0f, 0.0f, 0.0f, -1.0f, inf},   // between them: miss
        };
        const std::vector<RtaHit> hits = ctx.trace(rays);
        int failures = 0;
        auto expect = [&](bool ok, const char* what) {
            if (!ok) {
                std::fprintf(stderr, "FAIL: %s\n", what);
                ++failures;
            }
        };
        expect(rtanim::instance_of(hits[0]) == left && std::fabs(hits[0].t - 4.5f) < 1e-5f, "left cube at t = 4.5");
        expect(rtanim::instance_of(hits[1]) == right && std::fabs(hits[1].t - 4.5f) < 1e-5f, "right cube at t = 4.5");
        expect(!rtanim::is_hit(hits[2]), "miss between the cubes");
        expect(std::fabs(hits[0].ng_z - 1.0f) < 1e-5f, "top face normal is +z");

        // The same scene through a 16x16 packet from a common origin.
        std::vector<RtaRay> cam;
        for (int y = 0; y < 16; ++y)
            for (int x = 0; x < 16; ++x)
                cam.push_back({0.0f, 0.0f, 8.0f, 0.0f, (x - 7.5f) / 20.0f, (y - 7.5f) / 50.0f, -1.0f, inf});
        RtaPacket packet;
        RtaPacketHit out;
        rtanim::make_packet(cam.data(), cam.size(), packet, RTA_PACKET_COMMON_ORIGIN);
        ctx.trace_packet(packet, out);
        const std::vector<RtaHit> single = ctx.trace(cam);
        int covered = 0;
        for (size_t i = 0; i < cam.size(); ++i) {
            const RtaHit h = rtanim::hit_at(out, i);
            expect(h.t == single[i].t && h.instance_id == single[i].instance_id, "packet equals single rays");
            covered += rtanim::is_hit(h);
        }
        std::printf("packet: %d of %zu rays hit a cube\n", covered, cam.size());
        expect(covered > 0 && covered < 256, "the camera sees both cubes and background");

        // Misuse is reported with the library's message.
        try {
            ctx.pop_matrix();
            expect(false, "pop on an empty stack must throw");
        } catch (const rtanim::Error& e) {
            std::printf("expected error: %s\n", e.what());
            expect(e.status() == RTA_ERROR_INVALID_OPERATION, "status INVALID_OPERATION");
        }

        if (failures) return 1;
        std::printf("cmake example: all checks passed\n");
        return 0;
    } catch (const rtanim::Error& e) {
        std::fprintf(stderr, "rtanim error: %s\n", e.what());
        return 1;
    }
}
