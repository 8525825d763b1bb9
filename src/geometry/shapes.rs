//! Procedural meshes for built-in scenes, examples and tests.

use std::f32::consts::TAU;

use super::MeshData;

/// A closed torus around the y axis: `n` segments around, `m` around the tube (2nm triangles).
pub fn torus(n: usize, m: usize, big: f32, small: f32) -> MeshData {
    let mut mesh = MeshData::default();
    for i in 0..n {
        for j in 0..m {
            let (a, b) = (i as f32 / n as f32 * TAU, j as f32 / m as f32 * TAU);
            let r = big + small * b.cos();
            mesh.vertices
                .push([r * a.cos(), small * b.sin(), r * a.sin()]);
        }
    }
    let id = |i: usize, j: usize| ((i % n) * m + (j % m)) as u32;
    for i in 0..n {
        for j in 0..m {
            mesh.triangles
                .push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            mesh.triangles
                .push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    mesh
}

/// A UV sphere of radius `r` at the origin with `n` segments and `n / 2` rings.
pub fn sphere(n: usize, r: f32) -> MeshData {
    let rings = (n / 2).max(2);
    let mut mesh = MeshData::default();
    for j in 0..=rings {
        let phi = j as f32 / rings as f32 * std::f32::consts::PI;
        for i in 0..n {
            let th = i as f32 / n as f32 * TAU;
            mesh.vertices.push([
                r * phi.sin() * th.cos(),
                r * phi.cos(),
                r * phi.sin() * th.sin(),
            ]);
        }
    }
    let id = |i: usize, j: usize| (j * n + i % n) as u32;
    for j in 0..rings {
        for i in 0..n {
            if j > 0 {
                mesh.triangles
                    .push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            }
            if j + 1 < rings {
                mesh.triangles
                    .push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
            }
        }
    }
    mesh
}

/// A flat `nx` x `ny` grid in the xy plane spanning `[0, w] x [0, h]`.
pub fn grid(nx: usize, ny: usize, w: f32, h: f32) -> MeshData {
    let mut mesh = MeshData::default();
    for j in 0..=ny {
        for i in 0..=nx {
            mesh.vertices
                .push([w * i as f32 / nx as f32, h * j as f32 / ny as f32, 0.0]);
        }
    }
    let id = |i: usize, j: usize| (j * (nx + 1) + i) as u32;
    for j in 0..ny {
        for i in 0..nx {
            mesh.triangles
                .push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            mesh.triangles
                .push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    mesh
}

/// The same triangles with no shared vertices (3 per triangle), so each can move on its own.
pub fn unshared(mesh: &MeshData) -> MeshData {
    let mut out = MeshData::default();
    for t in &mesh.triangles {
        let b = out.vertices.len() as u32;
        out.vertices
            .extend(t.iter().map(|&i| mesh.vertices[i as usize]));
        out.triangles.push([b, b + 1, b + 2]);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_and_indices() {
        let t = torus(8, 4, 2.0, 0.5);
        assert_eq!((t.vertices.len(), t.triangles.len()), (32, 64));
        let s = sphere(8, 1.0);
        assert_eq!(s.triangles.len(), 2 * 8 * 4 - 2 * 8);
        let g = grid(3, 2, 1.0, 1.0);
        assert_eq!((g.vertices.len(), g.triangles.len()), (12, 12));
        let u = unshared(&g);
        assert_eq!(u.vertices.len(), 36);
        for m in [t, s, g, u] {
            assert!(m
                .triangles
                .iter()
                .flatten()
                .all(|&i| (i as usize) < m.vertices.len()));
        }
    }
}
