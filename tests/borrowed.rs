//! The CPU algorithms on an engine's own buffers ([`MeshView`]): interleaved vertices with other
//! attributes between, v-down texture coordinates, no copy into a `Mesh`. The tangents must be
//! the bits the same mesh gives as a `Mesh`, and bad layouts the problems a `Mesh` would give.

use tbn::{Algorithm, Mesh, MeshProblem, MeshView, Strided, Uvs};

/// Floats per interleaved vertex: a colour (4), position (3), normal (3), uv (2), joints (1).
const FLOATS: usize = 13;
const STRIDE: usize = 4 * FLOATS;
const POSITION: usize = 4 * 4;
const NORMAL: usize = 7 * 4;
const UV: usize = 10 * 4;

/// `mesh` as one interleaved buffer, with its uvs stored v-down (as glTF stores them).
fn interleaved(mesh: &Mesh) -> Vec<f32> {
    let mut floats = Vec::with_capacity(mesh.vertex_count() * FLOATS);
    for v in 0..mesh.vertex_count() {
        let [x, y, z] = mesh.positions[v];
        let [nx, ny, nz] = mesh.normals.as_ref().map_or([0.0; 3], |n| n[v]);
        let [u, w] = mesh.uvs[v];
        floats.extend_from_slice(&[0.25, 0.5, 0.75, 1.0, x, y, z, nx, ny, nz, u, 1.0 - w, 7.0]);
    }
    floats
}

/// A view of [`interleaved`]'s buffer (with normals when `mesh` has them).
fn view<'a>(mesh: &Mesh, bytes: &'a [u8], indices: &'a [u32]) -> MeshView<'a> {
    let count = mesh.vertex_count();
    MeshView {
        positions: Strided::new("POSITION", &bytes[POSITION..], STRIDE, count).unwrap(),
        uvs: Uvs {
            values: Strided::new("TEXCOORD", &bytes[UV..], STRIDE, count).unwrap(),
            v_down: true,
        },
        normals: mesh
            .normals
            .as_ref()
            .map(|_| Strided::new("NORMAL", &bytes[NORMAL..], STRIDE, count).unwrap()),
        indices,
    }
}

/// The same mesh whose v-down uvs a `Mesh` would hold after `1 - v` (the bits the view reads).
fn as_loaded(mesh: &Mesh) -> Mesh {
    let mut loaded = mesh.clone();
    for uv in &mut loaded.uvs {
        uv[1] = 1.0 - (1.0 - uv[1]);
    }
    loaded
}

#[test]
fn interleaved_v_down_buffers_give_the_mesh_bits() {
    let mut welding = tbn::generate::uv_sphere(24, 12);
    // Every vertex twice (the second copy unused but for the even faces): MikkTSpace welds.
    let count = welding.vertex_count() as u32;
    welding.positions.extend_from_within(..);
    welding.uvs.extend_from_within(..);
    if let Some(normals) = welding.normals.as_mut() {
        normals.extend_from_within(..);
    }
    for (corner, index) in welding.indices.iter_mut().enumerate() {
        if corner / 3 % 2 == 0 {
            *index += count;
        }
    }
    let meshes = [
        ("mirrored torus", tbn::generate::mirrored_torus(48, 24)),
        ("sphere", tbn::generate::uv_sphere(32, 16)),
        (
            "noisy grid, no normals",
            tbn::generate::grid(40, 4.0, false),
        ),
        (
            "mirrored grid, no normals",
            tbn::generate::grid(40, 1.0, true),
        ),
        ("welding sphere", welding),
    ];
    for (name, mesh) in meshes {
        let floats = interleaved(&mesh);
        let view = view(&mesh, bytemuck::cast_slice(&floats), &mesh.indices);
        let expected_mesh = as_loaded(&mesh);
        for algorithm in [Algorithm::Mikktspace, Algorithm::Lengyel] {
            let expected = algorithm.compute_cpu(&expected_mesh, name).unwrap();
            let borrowed = algorithm.compute_cpu(view, name).unwrap();
            let bits = |t: &tbn::Tangents| -> Vec<[u32; 4]> {
                t.tangents.iter().map(|v| v.map(f32::to_bits)).collect()
            };
            assert_eq!(bits(&borrowed), bits(&expected), "{name}, {algorithm:?}");
            assert_eq!(borrowed.indices, expected.indices, "{name}, {algorithm:?}");
            assert_eq!(borrowed.source, expected.source, "{name}, {algorithm:?}");
            assert_eq!(borrowed.stats, expected.stats, "{name}, {algorithm:?}");
        }
    }
}

#[test]
fn a_bad_view_gives_the_problem_a_mesh_gives() {
    let mesh = tbn::generate::mirrored_torus(8, 4);
    let mut floats = interleaved(&mesh);
    let mut indices = mesh.indices.clone();
    // Off by one, a NaN normal, then both.
    indices[5] = mesh.vertex_count() as u32;
    floats[3 * FLOATS + 8] = f32::NAN;
    let problem = |view: MeshView| match Algorithm::Mikktspace.compute_cpu(view, "view") {
        Err(tbn::Error::InvalidMesh { problem, .. }) => format!("{problem:?}"),
        other => panic!("expected a mesh problem, got {other:?}"),
    };
    let mut broken = mesh.clone();
    broken.indices = indices.clone();
    broken.normals.as_mut().unwrap()[3][1] = f32::NAN;
    let expected = format!("{:?}", broken.validate().unwrap_err());
    assert!(expected.contains("IndexOutOfRange"), "{expected}");
    assert_eq!(
        problem(view(&mesh, bytemuck::cast_slice(&floats), &indices)),
        expected
    );
    let fixed = &mesh.indices;
    assert_eq!(
        problem(view(&mesh, bytemuck::cast_slice(&floats), fixed)),
        format!("{:?}", {
            broken.indices = mesh.indices.clone();
            broken.validate().unwrap_err()
        })
    );
    // A buffer that ends inside the last vertex's uv, and overlapping items.
    let bytes: &[u8] = bytemuck::cast_slice(&floats);
    let short = &bytes[..bytes.len() - 3 * 4];
    assert_eq!(
        Strided::<2>::new("TEXCOORD", &short[UV..], STRIDE, mesh.vertex_count()).unwrap_err(),
        MeshProblem::BufferTooSmall {
            attribute: "TEXCOORD",
            needed: (mesh.vertex_count() - 1) * STRIDE + 8,
            found: short.len() - UV,
        }
    );
    assert!(matches!(
        Strided::<3>::new("POSITION", bytes, 8, 2),
        Err(MeshProblem::StrideTooSmall { .. })
    ));
}
