//! Helpers shared by the integration tests: the GPU (with validation, never skipped silently),
//! the corpus folder, and comparisons.
#![allow(dead_code)]

use std::path::PathBuf;
use tbn::gpu::{ContextOptions, Gpu, Validation};

/// The validation mode the suite runs under: `TBN_VALIDATION=off|core|sync` (default core).
pub fn validation() -> Validation {
    match std::env::var("TBN_VALIDATION").as_deref() {
        Ok("off") => Validation::Off,
        Ok("sync") => Validation::Synchronization,
        _ => Validation::Core,
    }
}

/// A GPU backend with validation on, or `None` (said out loud) when there is no Vulkan
/// device. With `TBN_REQUIRE_GPU=1` (CI) a missing device fails the test instead.
pub fn gpu() -> Option<Gpu> {
    match Gpu::new(&ContextOptions {
        device: None,
        validation: validation(),
        graphics: false,
    }) {
        Ok(gpu) => Some(gpu),
        Err(e) => {
            if std::env::var("TBN_REQUIRE_GPU").is_ok_and(|v| v == "1") {
                panic!("TBN_REQUIRE_GPU=1 but no usable Vulkan device: {e}");
            }
            eprintln!("SKIPPED: no usable Vulkan device ({e}); set TBN_REQUIRE_GPU=1 to make this a failure");
            None
        }
    }
}

/// Fails the test when the validation layers said anything.
pub fn assert_no_validation_messages(gpu: &Gpu) {
    let messages = gpu.take_messages();
    assert!(
        messages.is_empty(),
        "{} validation message(s):\n{}",
        messages.len(),
        messages.join("\n")
    );
}

/// The test corpus, `tests/data` (real meshes, each folder with its licence and source), or
/// `TBN_CORPUS` (the device pack carries a copy).
pub fn corpus() -> PathBuf {
    let root = std::env::var_os("TBN_CORPUS")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data"));
    assert!(
        root.is_dir(),
        "the corpus folder {} is missing",
        root.display()
    );
    root
}

#[allow(unused_imports)]
pub use tbn::angle_degrees;

/// Every .obj, .gltf and .glb under `tests/data`, sorted.
pub fn corpus_mesh_files() -> Vec<PathBuf> {
    let mut files = Vec::new();
    let mut stack = vec![corpus()];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                stack.push(path);
            } else if matches!(
                path.extension().and_then(|e| e.to_str()),
                Some("obj" | "glb" | "gltf")
            ) {
                files.push(path);
            }
        }
    }
    files.sort();
    files
}

/// MikkTSpace's view of an indexed mesh (corners in index order), recording what it outputs.
struct Oracle<'a> {
    mesh: &'a tbn::Mesh,
    normals: &'a [[f32; 3]],
    out: Vec<[f32; 4]>,
}

impl bevy_mikktspace::Geometry for Oracle<'_> {
    fn num_faces(&self) -> usize {
        self.mesh.triangle_count()
    }
    fn num_vertices_of_face(&self, _face: usize) -> usize {
        3
    }
    fn position(&self, face: usize, vert: usize) -> [f32; 3] {
        self.mesh.positions[self.mesh.indices[face * 3 + vert] as usize]
    }
    fn normal(&self, face: usize, vert: usize) -> [f32; 3] {
        self.normals[self.mesh.indices[face * 3 + vert] as usize]
    }
    fn tex_coord(&self, face: usize, vert: usize) -> [f32; 2] {
        self.mesh.uvs[self.mesh.indices[face * 3 + vert] as usize]
    }
    fn set_tangent_encoded(&mut self, tangent: [f32; 4], face: usize, vert: usize) {
        self.out[face * 3 + vert] = tangent;
    }
}

/// The `bevy_mikktspace` crate's tangent per corner (index order) for `normals` and tbn's v-up
/// UVs (so its `w` is glTF's directly). The benchmark times this as the peer.
pub fn bevy_tangents(mesh: &tbn::Mesh, normals: &[[f32; 3]]) -> Vec<[f32; 4]> {
    let mut oracle = Oracle {
        mesh,
        normals,
        out: vec![[0.0; 4]; mesh.indices.len()],
    };
    assert!(
        bevy_mikktspace::generate_tangents(&mut oracle),
        "bevy_mikktspace failed"
    );
    oracle.out
}

/// meshoptimizer 1.3's `meshopt_generateTangents` per corner (index order) for tbn's unit
/// normals and v-up uvs (its `w` is then glTF's, as bevy's is); `compatible`: its
/// MikkTSpace-compatible mode.
pub fn meshopt_tangents(mesh: &tbn::Mesh, normals: &[[f32; 3]], compatible: bool) -> Vec<[f32; 4]> {
    let uvs = &mesh.uvs;
    let options = if compatible {
        meshopt::TangentOptions::Compatible
    } else {
        meshopt::TangentOptions::None
    };
    meshopt::generate_tangents(Some(&mesh.indices), &mesh.positions, normals, uvs, options)
}

/// [`bevy_tangents`] fed tbn's unit normals, welded as MikkTSpace welds the mesh's own: where
/// copies of a vertex have normals that differ in their input bits but normalise to one vector,
/// each further input is fed one ulp further off (a change of about 1e-5 degrees), so that the
/// oracle keeps them apart as the C code given the input normals would.
pub fn mikktspace_oracle(mesh: &tbn::Mesh) -> Vec<[f32; 4]> {
    let mut normals = tbn::normals::unit_normals(mesh);
    if let Some(input) = &mesh.normals {
        let bits = |v: &[f32]| v.iter().map(|x| (x + 0.0).to_bits()).collect::<Vec<u32>>();
        let mut seen: std::collections::HashMap<Vec<u32>, Vec<Vec<u32>>> = Default::default();
        for v in 0..mesh.vertex_count() {
            if tbn::math::normalized(glam::Vec3::from(input[v])).is_none() {
                continue; // repaired: welds on its unit normal
            }
            let key = [&mesh.positions[v][..], &normals[v], &mesh.uvs[v]].concat();
            let inputs = seen.entry(bits(&key)).or_default();
            let distinct = match inputs.iter().position(|i| *i == bits(&input[v])) {
                Some(k) => k,
                None => {
                    inputs.push(bits(&input[v]));
                    inputs.len() - 1
                }
            };
            let n = &mut normals[v];
            let largest = (0..3)
                .max_by(|&a, &b| n[a].abs().total_cmp(&n[b].abs()))
                .unwrap();
            n[largest] = f32::from_bits(n[largest].to_bits() - distinct as u32);
        }
    }
    bevy_tangents(mesh, &normals)
}

/// Agreement of per-corner tangents `ours` with `reference`: corners within 0.01 degrees, w
/// agreement on the corners `counted` selects, and the largest angle.
#[derive(Debug, Default, Clone, Copy)]
pub struct Agreement {
    pub corners: usize,
    pub within_001: usize,
    pub w_counted: usize,
    pub w_agree: usize,
    pub max_angle: f64,
}

impl Agreement {
    pub fn measure(
        ours: &[[f32; 4]],
        reference: &[[f32; 4]],
        counted: impl Fn(usize) -> bool,
    ) -> Self {
        let mut a = Agreement {
            corners: ours.len(),
            ..Agreement::default()
        };
        for (c, (x, y)) in ours.iter().zip(reference).enumerate() {
            let angle = angle_degrees(*x, *y);
            let angle = if angle.is_nan() { 180.0 } else { angle };
            a.max_angle = a.max_angle.max(angle);
            if angle <= 0.01 {
                a.within_001 += 1;
            }
            if counted(c) {
                a.w_counted += 1;
                if x[3] == y[3] {
                    a.w_agree += 1;
                }
            }
        }
        a
    }

    pub fn share_within_001(&self) -> f64 {
        self.within_001 as f64 / self.corners as f64
    }
}

/// A UV sphere as a grid of `(segments + 1) x (rings + 1)` vertices whose first and last rows
/// all sit at the poles (as exporters write one), each quad split along a fixed diagonal: the
/// triangles with two corners at a pole are degenerate, and some pole vertices belong to them
/// alone.
pub fn pole_row_sphere(segments: u32, rings: u32) -> tbn::Mesh {
    let mut mesh = tbn::Mesh::default();
    for y in 0..=rings {
        let theta = std::f32::consts::PI * y as f32 / rings as f32;
        for x in 0..=segments {
            let phi = 2.0 * std::f32::consts::PI * x as f32 / segments as f32;
            let p = if y == 0 || y == rings {
                [0.0, theta.cos(), 0.0]
            } else {
                [
                    theta.sin() * phi.cos(),
                    theta.cos(),
                    theta.sin() * phi.sin(),
                ]
            };
            mesh.positions.push(p);
            // u runs against x: mirrored (w = -1 on every ordinary face) with this winding.
            let u = 1.0 - x as f32 / segments as f32;
            mesh.uvs.push([u, 1.0 - y as f32 / rings as f32]);
        }
    }
    let row = segments + 1;
    for y in 0..rings {
        for x in 0..segments {
            let (a, b) = (y * row + x, y * row + x + 1);
            let (d, e) = (a + row, b + row);
            mesh.indices.extend([a, d, e, a, e, b]);
        }
    }
    mesh.with_smooth_normals()
}

/// `mesh` with every corner its own vertex, each a copy of its corner's vertex (what an
/// unindexed file gives): the weld puts the copies back together.
pub fn unindexed(mesh: &tbn::Mesh) -> tbn::Mesh {
    let each = |c: &u32| *c as usize;
    tbn::Mesh {
        positions: mesh
            .indices
            .iter()
            .map(|c| mesh.positions[each(c)])
            .collect(),
        uvs: mesh.indices.iter().map(|c| mesh.uvs[each(c)]).collect(),
        normals: (mesh.normals.as_ref())
            .map(|normals| mesh.indices.iter().map(|c| normals[each(c)]).collect()),
        indices: (0..mesh.indices.len() as u32).collect(),
    }
}
