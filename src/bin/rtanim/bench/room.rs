//! An enclosed room for `bench --table2`, after the reference's erw6 and conference scenes:
//! a closed box (walls, floor and ceiling tessellated), a conference table with chairs around
//! it, a cabinet, and the shared meshes standing on the table, with the camera inside, so that
//! every primary ray hits something. One static mesh, as the reference's scenes are.

use glam::Vec3;
use rtanim::io::MeshData;

use super::assets::Assets;
use super::scenario::View;
use crate::render::Camera;

/// Half extents of the room (x, z) and its height.
const HALF_X: f32 = 6.0;
const HALF_Z: f32 = 4.5;
const HEIGHT: f32 = 3.2;
/// Table top height.
const TABLE: f32 = 0.78;

/// Appends an axis-aligned box from `lo` to `hi`, each face split into `n` x `n` quads.
fn cuboid(out: &mut MeshData, lo: Vec3, hi: Vec3, n: usize) {
    for axis in 0..3 {
        let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
        for side in [lo[axis], hi[axis]] {
            let base = out.vertices.len() as u32;
            for j in 0..=n {
                for i in 0..=n {
                    let mut p = Vec3::ZERO;
                    p[axis] = side;
                    p[u] = lo[u] + (hi[u] - lo[u]) * i as f32 / n as f32;
                    p[v] = lo[v] + (hi[v] - lo[v]) * j as f32 / n as f32;
                    out.vertices.push(p.into());
                }
            }
            let row = n as u32 + 1;
            for j in 0..n as u32 {
                for i in 0..n as u32 {
                    let a = base + j * row + i;
                    out.triangles.push([a, a + 1, a + row + 1]);
                    out.triangles.push([a, a + row + 1, a + row]);
                }
            }
        }
    }
}

/// Appends `mesh` scaled by `scale`, turned by `yaw` radians about +Y, then moved by `at`.
fn place(out: &mut MeshData, mesh: &MeshData, scale: f32, yaw: f32, at: Vec3) {
    let base = out.vertices.len() as u32;
    let (s, c) = yaw.sin_cos();
    out.vertices.extend(mesh.vertices.iter().map(|p| {
        let q = Vec3::from(*p) * scale;
        <[f32; 3]>::from(Vec3::new(c * q.x + s * q.z, q.y, -s * q.x + c * q.z) + at)
    }));
    out.triangles
        .extend(mesh.triangles.iter().map(|t| t.map(|i| i + base)));
}

/// A chair at `at` (floor level) facing +z, turned by `yaw`.
fn chair(out: &mut MeshData, at: Vec3, yaw: f32) {
    let mut c = MeshData {
        vertices: Vec::new(),
        triangles: Vec::new(),
    };
    let (w, seat) = (0.22, 0.45);
    for (x, z) in [
        (-w, -w),
        (w - 0.04, -w),
        (-w, w - 0.04),
        (w - 0.04, w - 0.04),
    ] {
        cuboid(
            &mut c,
            Vec3::new(x, 0.0, z),
            Vec3::new(x + 0.04, seat, z + 0.04),
            1,
        );
    }
    cuboid(
        &mut c,
        Vec3::new(-w, seat, -w),
        Vec3::new(w, seat + 0.05, w),
        2,
    );
    cuboid(
        &mut c,
        Vec3::new(-w, seat + 0.05, -w),
        Vec3::new(w, seat + 0.55, -w + 0.05),
        2,
    );
    place(out, &c, 1.0, yaw, at);
}

/// The room's mesh and the view from inside it.
pub fn room(assets: &Assets) -> Result<(MeshData, View), String> {
    let mut m = MeshData {
        vertices: Vec::new(),
        triangles: Vec::new(),
    };
    // The shell: a closed box, seen from inside.
    cuboid(
        &mut m,
        Vec3::new(-HALF_X, 0.0, -HALF_Z),
        Vec3::new(HALF_X, HEIGHT, HALF_Z),
        16,
    );
    // The conference table: a top on four legs.
    let (tx, tz) = (3.6, 1.0);
    cuboid(
        &mut m,
        Vec3::new(-tx, TABLE - 0.06, -tz),
        Vec3::new(tx, TABLE, tz),
        4,
    );
    for (x, z) in [
        (-tx, -tz),
        (tx - 0.1, -tz),
        (-tx, tz - 0.1),
        (tx - 0.1, tz - 0.1),
    ] {
        cuboid(
            &mut m,
            Vec3::new(x + 0.05, 0.0, z + 0.05),
            Vec3::new(x + 0.1, TABLE - 0.06, z + 0.1),
            1,
        );
    }
    // Six chairs along each side facing the table, one at each end.
    for i in 0..6 {
        let x = -3.0 + 1.2 * i as f32;
        chair(&mut m, Vec3::new(x, 0.0, -tz - 0.45), 0.0);
        chair(&mut m, Vec3::new(x, 0.0, tz + 0.45), std::f32::consts::PI);
    }
    chair(
        &mut m,
        Vec3::new(-tx - 0.5, 0.0, 0.0),
        std::f32::consts::FRAC_PI_2,
    );
    chair(
        &mut m,
        Vec3::new(tx + 0.5, 0.0, 0.0),
        -std::f32::consts::FRAC_PI_2,
    );
    // A cabinet against the far wall.
    cuboid(
        &mut m,
        Vec3::new(-2.0, 0.0, HALF_Z - 0.5),
        Vec3::new(2.0, 1.1, HALF_Z - 0.02),
        3,
    );
    // The shared meshes on the table (normalised to 2 units tall by the assets: 0.25 scale).
    for (file, x, yaw) in [
        ("bunny.off", -2.2, 0.6),
        ("armadillo.off", 0.0, -0.4),
        ("camel.off", 2.2, 1.2),
    ] {
        let mesh = assets.mesh(file, 2.0)?;
        place(&mut m, &mesh, 0.25, yaw, Vec3::new(x, TABLE, 0.0));
    }
    let eye = Vec3::new(-HALF_X + 0.6, 1.7, -HALF_Z + 0.6);
    let view = View {
        cam: Camera {
            eye,
            target: Vec3::new(1.0, TABLE, 0.6),
            fov_deg: 60.0,
        },
        light: Vec3::new(0.0, HEIGHT - 0.2, 0.0),
        radius: Vec3::new(HALF_X, HEIGHT * 0.5, HALF_Z).length(),
    };
    Ok((m, view))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cuboid_is_closed() {
        let mut m = MeshData {
            vertices: Vec::new(),
            triangles: Vec::new(),
        };
        cuboid(&mut m, Vec3::ZERO, Vec3::ONE, 3);
        assert_eq!(m.triangles.len(), 6 * 9 * 2);
        // Every triangle lies on one face of the box.
        for t in &m.triangles {
            let p = t.map(|i| Vec3::from(m.vertices[i as usize]));
            let on_face = (0..3).any(|a| {
                [0.0, 1.0]
                    .iter()
                    .any(|&s| p.iter().all(|q| (q[a] - s).abs() < 1e-6))
            });
            assert!(on_face, "{p:?}");
        }
    }
}
