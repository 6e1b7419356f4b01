//! Generated meshes for the demo, the tests and the benchmarks: a torus with mirrored UVs, a
//! UV sphere with poles, and a grid with optional noise and a mirrored half.

use crate::mesh::Mesh;
use std::f32::consts::TAU;

/// A torus of `major` x `minor` quads (2 triangles each) whose u coordinate runs 0 → 1 → 0
/// around the ring, so the two halves are mirror images in UV space (mirror seams at u = 0
/// and u = 1). Normals are analytic; seam vertices are duplicated, as an exporter would.
pub fn mirrored_torus(major: u32, minor: u32) -> Mesh {
    let (major, minor) = (major.max(3), minor.max(3));
    let (ring_radius, tube_radius) = (1.0f32, 0.35f32);
    let mut mesh = Mesh {
        normals: Some(Vec::new()),
        ..Mesh::default()
    };
    for i in 0..=major {
        let s = i as f32 / major as f32;
        let u = if 2 * i <= major {
            2.0 * s
        } else {
            2.0 - 2.0 * s
        };
        let (sin_a, cos_a) = (s * TAU).sin_cos();
        for j in 0..=minor {
            let v = j as f32 / minor as f32;
            let (sin_b, cos_b) = (v * TAU).sin_cos();
            let r = ring_radius + tube_radius * cos_b;
            mesh.positions
                .push([r * cos_a, r * sin_a, tube_radius * sin_b]);
            mesh.normals
                .as_mut()
                .unwrap()
                .push([cos_b * cos_a, cos_b * sin_a, sin_b]);
            mesh.uvs.push([u, v]);
        }
    }
    mesh.indices = grid_indices(major, minor);
    mesh
}

/// A UV sphere of `segments` x `rings` cells: quads between the rings and a fan of triangles at
/// each pole, with one pole vertex per segment at the segment's middle u (as exporters write it),
/// so the pole triangles form the classic tiny, converging UV charts.
pub fn uv_sphere(segments: u32, rings: u32) -> Mesh {
    let (segments, rings) = (segments.max(3), rings.max(3));
    let mut mesh = Mesh {
        normals: Some(Vec::new()),
        ..Mesh::default()
    };
    let push = |mesh: &mut Mesh, u: f32, v: f32| {
        let (sin_a, cos_a) = (u * TAU).sin_cos();
        let (sin_b, cos_b) = (v * std::f32::consts::PI).sin_cos();
        let n = [sin_b * cos_a, sin_b * sin_a, -cos_b];
        mesh.positions.push(n);
        mesh.normals.as_mut().unwrap().push(n);
        mesh.uvs.push([u, v]);
    };
    // Ring vertices, column by column: (segments + 1) x (rings - 1).
    for i in 0..=segments {
        for j in 1..rings {
            push(
                &mut mesh,
                i as f32 / segments as f32,
                j as f32 / rings as f32,
            );
        }
    }
    let stride = rings - 1;
    let south = mesh.positions.len() as u32;
    for i in 0..segments {
        push(&mut mesh, (i as f32 + 0.5) / segments as f32, 0.0);
    }
    let north = mesh.positions.len() as u32;
    for i in 0..segments {
        push(&mut mesh, (i as f32 + 0.5) / segments as f32, 1.0);
    }
    for i in 0..segments {
        let (a, b) = (i * stride, (i + 1) * stride);
        mesh.indices.extend_from_slice(&[south + i, b, a]);
        for j in 0..stride - 1 {
            mesh.indices
                .extend_from_slice(&[a + j, b + j, b + j + 1, a + j, b + j + 1, a + j + 1]);
        }
        mesh.indices
            .extend_from_slice(&[a + stride - 1, b + stride - 1, north + i]);
    }
    mesh
}

/// A flat `cells` x `cells` grid in the xy plane with z noise of amplitude `noise` (a fixed
/// hash, so the same every run); with `mirrored`, the u coordinate of the right half runs back
/// towards 0. Normals are left out (callers add smooth ones with `Mesh::with_smooth_normals`).
pub fn grid(cells: u32, noise: f32, mirrored: bool) -> Mesh {
    let cells = cells.max(1);
    let mut mesh = Mesh::default();
    for i in 0..=cells {
        let x = i as f32 / cells as f32;
        let u = if mirrored && 2 * i > cells {
            2.0 - 2.0 * x
        } else if mirrored {
            2.0 * x
        } else {
            x
        };
        for j in 0..=cells {
            let y = j as f32 / cells as f32;
            let z = noise * (hash(i, j) - 0.5) / cells as f32;
            mesh.positions.push([x, y, z]);
            mesh.uvs.push([u, y]);
        }
    }
    mesh.indices = grid_indices(cells, cells);
    mesh
}

/// Indices of a `(columns + 1) x (rows + 1)` vertex lattice laid out column by column,
/// two counter-clockwise triangles per cell.
fn grid_indices(columns: u32, rows: u32) -> Vec<u32> {
    let stride = rows + 1;
    let mut indices = Vec::with_capacity((columns * rows * 6) as usize);
    for i in 0..columns {
        for j in 0..rows {
            let a = i * stride + j;
            let b = (i + 1) * stride + j;
            indices.extend_from_slice(&[a, b, b + 1, a, b + 1, a + 1]);
        }
    }
    indices
}

/// A deterministic value in [0, 1) for lattice point (i, j).
fn hash(i: u32, j: u32) -> f32 {
    let mut h = i.wrapping_mul(0x9E37_79B1) ^ j.wrapping_mul(0x85EB_CA77);
    h ^= h >> 15;
    h = h.wrapping_mul(0x2C1B_3C6D);
    h ^= h >> 12;
    (h >> 8) as f32 / (1u32 << 24) as f32
}

/// A torus with about `triangles` triangles (for benchmarks and size tests).
pub fn torus_with_triangles(triangles: u64) -> Mesh {
    let quads = (triangles / 2).max(9) as f64;
    let minor = (quads.sqrt() / 1.25).round().max(3.0) as u32;
    let major = (quads / minor as f64).round().max(3.0) as u32;
    mirrored_torus(major, minor)
}
