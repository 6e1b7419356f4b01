//! Property tests on random meshes (proptest): every output is finite, unit length, orthogonal
//! to its normal, has |w| = 1 shared by each triangle's corners, and the GPU agrees with the CPU.

mod common;

use glam::Vec3;
use proptest::prelude::*;
use tbn::{Algorithm, Mesh};

/// Random meshes: coordinates from a small grid of values (so exact duplicates, zero-area and
/// det = 0 triangles happen often), random winding, optional normals (some zero).
fn meshes() -> impl Strategy<Value = Mesh> {
    let coordinate = prop_oneof![
        Just(0.0f32),
        Just(1.0),
        Just(-1.0),
        Just(0.5),
        -1000.0f32..1000.0,
        -1e-3f32..1e-3
    ];
    (3usize..40)
        .prop_flat_map(move |vertices| {
            (
                prop::collection::vec(prop::array::uniform3(coordinate.clone()), vertices),
                prop::collection::vec(
                    prop::array::uniform2(prop_oneof![Just(0.0f32), Just(1.0), 0.0f32..1.0]),
                    vertices,
                ),
                prop::option::of(prop::collection::vec(
                    prop::array::uniform3(prop_oneof![Just(0.0f32), -1.0f32..1.0]),
                    vertices,
                )),
                prop::collection::vec(0..vertices as u32, 3..120),
            )
        })
        .prop_map(|(positions, uvs, normals, mut indices)| {
            indices.truncate(indices.len() / 3 * 3);
            Mesh {
                positions,
                uvs,
                normals,
                indices,
            }
        })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn invariants_hold_on_random_meshes(mesh in meshes()) {
        for algorithm in [Algorithm::Mikktspace, Algorithm::Lengyel] {
            check_invariants(&mesh, algorithm)?;
        }
    }
}

/// Finite, unit, orthogonal to the normal, |w| = 1; each triangle's corners share w (for
/// mikktspace: faces with a tangent of their own; degenerate faces copy a neighbour's corners).
fn check_invariants(mesh: &Mesh, algorithm: Algorithm) -> Result<(), TestCaseError> {
    {
        let out = algorithm.compute_cpu(mesh, "random").unwrap();
        let normals = tbn::normals::unit_normals(mesh);
        for (v, t) in out.tangents.iter().enumerate() {
            prop_assert!(t.iter().all(|c| c.is_finite()), "{:?}", t);
            let xyz = Vec3::new(t[0], t[1], t[2]);
            prop_assert!((xyz.length() - 1.0).abs() < 1e-4, "length {}", xyz.length());
            let n = Vec3::from(normals[out.source[v] as usize]);
            prop_assert!(xyz.dot(n).abs() < 1e-3, "dot {}", xyz.dot(n));
            prop_assert!(t[3] == 1.0 || t[3] == -1.0);
        }
        for (f, tri) in out.indices.chunks_exact(3).enumerate() {
            let view = tbn::MeshView::from(mesh);
            let own = tbn::mikktspace::face_info(view.positions, view.uvs, view.indices, f);
            if algorithm == Algorithm::Mikktspace && own.flags & tbn::mikktspace::DEGENERATE != 0 {
                continue;
            }
            let w = out.tangents[tri[0] as usize][3];
            prop_assert!(tri.iter().all(|&i| out.tangents[i as usize][3] == w));
        }
    }
    Ok(())
}

#[test]
fn gpu_agrees_with_cpu_on_random_meshes() {
    let Some(gpu) = common::gpu() else { return };
    let mut runner = proptest::test_runner::TestRunner::new(ProptestConfig {
        cases: 64,
        ..ProptestConfig::default()
    });
    runner
        .run(&meshes(), |mesh| {
            for algorithm in [Algorithm::Mikktspace, Algorithm::Lengyel] {
                let cpu = algorithm.compute_cpu(&mesh, "random").unwrap();
                let (out, _) = gpu.compute(&mesh, algorithm, "random").unwrap();
                prop_assert_eq!(&cpu.indices, &out.indices);
                prop_assert_eq!(&cpu.source, &out.source);
                for (a, b) in cpu.tangents.iter().zip(&out.tangents) {
                    prop_assert_eq!(a[3], b[3]);
                    prop_assert!(common::angle_degrees(*a, *b) <= 0.001, "{:?} vs {:?}", a, b);
                }
            }
            Ok(())
        })
        .unwrap();
    common::assert_no_validation_messages(&gpu);
}

/// [`meshes`] with any zero normal replaced by `(0, 0, 1)`: a repaired normal is made by a
/// division and a square root on the device, so the decisions that read it are the device's.
fn meshes_with_usable_normals() -> impl Strategy<Value = Mesh> {
    meshes().prop_map(|mut mesh| {
        for n in mesh.normals.iter_mut().flatten() {
            if *n == [0.0; 3] {
                *n = [0.0, 0.0, 1.0];
            }
        }
        mesh
    })
}

/// A GPU whose divisions and square roots are moved by up to `ulps` ULP, as hardware may round
/// them (`PipelineOptions::simulated_gpu_ulps`).
fn simulated_gpu(ulps: u32) -> Option<tbn::gpu::Gpu> {
    common::gpu()?;
    Some(
        tbn::gpu::Gpu::with_pipeline_options(
            &tbn::gpu::ContextOptions {
                validation: common::validation(),
                ..Default::default()
            },
            &tbn::gpu::PipelineOptions {
                simulated_gpu_ulps: ulps,
                ..Default::default()
            },
        )
        .unwrap(),
    )
}

/// Random meshes are full of exact ties (shared coordinates, UV edges parallel to the normal,
/// zero areas): every decision (splits, sources, w) must still come out as the CPU's under a
/// hardware GPU's rounding.
#[test]
fn decisions_hold_on_random_meshes_under_simulated_gpu_rounding() {
    let Some(gpu) = simulated_gpu(3) else { return };
    // The same 256 meshes every run: a mesh can still hold a value within a few ULP of a tie
    // threshold (a sliver whose triple product sits on Lengyel's), where the device decides;
    // about 1 random mesh in 30,000 measured does.
    let mut runner = proptest::test_runner::TestRunner::new_with_rng(
        ProptestConfig {
            cases: 256,
            ..ProptestConfig::default()
        },
        proptest::test_runner::TestRng::deterministic_rng(
            proptest::test_runner::RngAlgorithm::ChaCha,
        ),
    );
    runner
        .run(&meshes_with_usable_normals(), |mesh| {
            for algorithm in [Algorithm::Mikktspace, Algorithm::Lengyel] {
                let cpu = algorithm.compute_cpu(&mesh, "random").unwrap();
                let (out, _) = gpu.compute(&mesh, algorithm, "random").unwrap();
                prop_assert_eq!(&cpu.indices, &out.indices, "{}", algorithm.name());
                prop_assert_eq!(&cpu.source, &out.source);
                // Only the decisions: on meshes this degenerate, MikkTSpace's sums can turn a
                // few ULP into degrees (docs/architecture.md, "Decisions on any conformant GPU").
                for (a, b) in cpu.tangents.iter().zip(&out.tangents) {
                    prop_assert_eq!(a[3], b[3], "{}", algorithm.name());
                }
            }
            Ok(())
        })
        .unwrap();
    common::assert_no_validation_messages(&gpu);
}
