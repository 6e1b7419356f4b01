//! Injected Vulkan failures (device lost, out of memory) at every allocation, the submit and the
//! wait: one clear error, a device that still works afterwards, a clean teardown under the
//! validation layers, and no output file from the command line.

mod fixtures;

mod common;

use ash::vk;
use std::process::Command;
use tbn::gpu::{FaultPoint, InjectedFault, LimitOverrides};
use tbn::Algorithm;

#[test]
fn every_injected_fault_is_one_clean_error() {
    let Some(gpu) = common::gpu() else { return };
    let messages = gpu.messages();
    let mesh = tbn::generate::mirrored_torus(24, 12);
    let (reference, _) = gpu
        .compute_with(
            &mesh,
            Algorithm::Mikktspace,
            "torus",
            &LimitOverrides::default(),
        )
        .unwrap();
    let mut injected = 0;
    for force_staging in [false, true] {
        let mut points: Vec<(FaultPoint, u32)> =
            (0..32).map(|n| (FaultPoint::Allocation, n)).collect();
        points.extend([(FaultPoint::Submit, 0), (FaultPoint::Wait, 0)]);
        for (point, nth) in points {
            for result in [
                vk::Result::ERROR_DEVICE_LOST,
                vk::Result::ERROR_OUT_OF_DEVICE_MEMORY,
            ] {
                let overrides = LimitOverrides {
                    force_staging,
                    fault: Some(InjectedFault { point, nth, result }),
                    ..Default::default()
                };
                match gpu.compute_with(&mesh, Algorithm::Mikktspace, "torus", &overrides) {
                    // Past the last allocation of a run the fault never fires.
                    Ok(_) => assert!(
                        point == FaultPoint::Allocation && nth >= 8,
                        "{point:?} {nth} did not fail"
                    ),
                    Err(error) => {
                        injected += 1;
                        let text = error.to_string();
                        assert!(
                            text.contains("(injected)") && !text.contains('\n'),
                            "{text}"
                        );
                        let oom = result == vk::Result::ERROR_OUT_OF_DEVICE_MEMORY;
                        assert_eq!(error.is_gpu_out_of_memory(), oom, "{text}");
                    }
                }
                common::assert_no_validation_messages(&gpu);
                // The device is still usable and gives the same bits.
                let (again, _) = gpu
                    .compute_with(
                        &mesh,
                        Algorithm::Mikktspace,
                        "torus",
                        &LimitOverrides {
                            force_staging,
                            ..Default::default()
                        },
                    )
                    .unwrap();
                assert_eq!(again, reference);
            }
        }
    }
    // 8 allocations a run (7 buffers and the scratch), 15 with staging; submit and wait.
    assert!(injected >= 2 * (8 + 15 + 4), "{injected} faults fired");
    drop(gpu);
    let at_teardown = messages.lock().unwrap().clone();
    assert!(
        at_teardown.is_empty(),
        "validation at teardown: {at_teardown:?}"
    );
}

fn run_cli(fault: &str, backend: &str) -> (std::process::Output, tempfile::TempDir) {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("quad.obj"),
        "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nf 1/1 2/2 3/3 4/4\n",
    )
    .unwrap();
    // `--device 0`: auto uses a software driver only when asked.
    let output = Command::new(fixtures::tbn_exe())
        .args([
            "quad.obj",
            "out.glb",
            "--backend",
            backend,
            "--device",
            "0",
            "--json",
        ])
        .current_dir(dir.path())
        .env("TBN_INJECT_FAULT", fault)
        .env(
            "TBN_VALIDATION",
            std::env::var("TBN_VALIDATION").unwrap_or_else(|_| "core".into()),
        )
        .output()
        .unwrap();
    (output, dir)
}

#[test]
fn the_command_line_reports_device_faults_and_writes_nothing() {
    let Some(gpu) = common::gpu() else { return };
    drop(gpu);
    for fault in [
        "allocation:0:oom",
        "allocation:4:lost",
        "submit:0:lost",
        "wait:0:lost",
        "wait:0:oom",
    ] {
        let (output, dir) = run_cli(fault, "gpu");
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(2), "{fault}: {stderr}");
        assert_eq!(stderr.lines().count(), 1, "{fault}: {stderr}");
        assert!(stderr.contains("injected"), "{fault}: {stderr}");
        assert!(!dir.path().join("out.glb").exists(), "{fault}");
    }
}

#[test]
fn auto_falls_back_to_the_cpu_and_says_so() {
    let Some(gpu) = common::gpu() else { return };
    drop(gpu);
    for fault in ["allocation:2:oom", "submit:0:lost"] {
        let (output, dir) = run_cli(fault, "auto");
        assert!(
            output.status.success(),
            "{fault}: {}",
            String::from_utf8_lossy(&output.stderr)
        );
        let report: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
        assert_eq!(report["backend"], "cpu", "{fault}");
        let warnings = report["warnings"].to_string();
        assert!(
            warnings.contains("used the CPU") && warnings.contains("injected"),
            "{fault}: {warnings}"
        );
        assert!(dir.path().join("out.glb").exists());
    }
}

/// Bytes the standalone path allocates for `mesh` (inputs, outputs, scratch), from the public
/// size functions.
fn device_bytes(mesh: &tbn::Mesh, algorithm: Algorithm) -> u64 {
    let (v, f) = (mesh.vertex_count() as u32, mesh.triangle_count() as u32);
    let sizes = tbn::gpu::output_sizes(algorithm, v, f);
    let inputs = 12 * f as u64 + 32 * v as u64;
    inputs
        + sizes.tangents
        + sizes.indices
        + sizes.info
        + tbn::gpu::TangentPipelines::scratch_size(tbn::gpu::ScratchCapacity {
            algorithm,
            vertices: v,
            triangles: f,
        })
}

/// The meshes as one, each moved 5 units further along x: independent pieces.
fn side_by_side(meshes: Vec<tbn::Mesh>) -> tbn::Mesh {
    let mut all = tbn::Mesh {
        normals: Some(Vec::new()),
        ..Default::default()
    };
    for (k, mesh) in meshes.into_iter().enumerate() {
        let base = all.vertex_count() as u32;
        let shift = 5.0 * k as f32;
        all.positions
            .extend(mesh.positions.iter().map(|p| [p[0] + shift, p[1], p[2]]));
        all.uvs.extend(&mesh.uvs);
        all.normals.as_mut().unwrap().extend(mesh.normals.unwrap());
        all.indices.extend(mesh.indices.iter().map(|i| i + base));
    }
    all
}

#[test]
fn a_mesh_the_device_has_no_memory_for_runs_in_smaller_chunks() {
    let Some(gpu) = common::gpu() else { return };
    // Three separate tori and an isolated vertex: independent pieces.
    let mut mesh = side_by_side(vec![
        tbn::generate::mirrored_torus(40, 20),
        tbn::generate::mirrored_torus(34, 16),
        tbn::generate::mirrored_torus(38, 16),
    ]);
    mesh.positions.push([9.0, 9.0, 9.0]);
    mesh.uvs.push([0.5, 0.5]);
    mesh.normals.as_mut().unwrap().push([0.0, 0.0, 1.0]);
    for algorithm in [Algorithm::Mikktspace, Algorithm::Lengyel] {
        let overrides = LimitOverrides {
            device_memory: Some(device_bytes(&mesh, algorithm) * 6 / 10),
            ..Default::default()
        };
        let whole = gpu.compute_with(&mesh, algorithm, "tori", &overrides);
        assert!(
            whole.as_ref().is_err_and(tbn::Error::is_gpu_out_of_memory),
            "{algorithm:?}: the whole mesh should not fit: {whole:?}"
        );
        let (chunked, _, chunks) = gpu
            .compute_in_chunks_with(&mesh, algorithm, "tori", &overrides)
            .unwrap();
        common::assert_no_validation_messages(&gpu);
        assert!(chunks >= 2, "{chunks} chunks");
        let cpu = algorithm.compute_cpu(&mesh, "tori").unwrap();
        assert_eq!(chunked.indices, cpu.indices, "{algorithm:?}");
        assert_eq!(chunked.source, cpu.source, "{algorithm:?}");
        assert_eq!(chunked.stats, cpu.stats, "{algorithm:?}");
        let bits = |t: &[[f32; 4]]| t.iter().map(|v| v.map(f32::to_bits)).collect::<Vec<_>>();
        assert_eq!(
            bits(&chunked.tangents),
            bits(&cpu.tangents),
            "{algorithm:?}"
        );
        eprintln!("{algorithm:?}: {chunks} chunks, identical to the whole mesh on the CPU");
        // One piece cannot be split: a clear out-of-memory error.
        let torus = tbn::generate::mirrored_torus(40, 20);
        let tight = LimitOverrides {
            device_memory: Some(device_bytes(&torus, algorithm) / 2),
            ..Default::default()
        };
        let error = gpu
            .compute_in_chunks_with(&torus, algorithm, "torus", &tight)
            .unwrap_err();
        assert!(error.to_string().contains("one connected piece"), "{error}");
    }
}

#[test]
fn auto_backend_says_it_used_smaller_chunks() {
    if common::gpu().is_none() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let scene_mesh = side_by_side(vec![
        tbn::generate::mirrored_torus(30, 16),
        tbn::generate::mirrored_torus(30, 16),
    ]);
    let budget = device_bytes(&scene_mesh, Algorithm::Mikktspace) * 7 / 10;
    let scene = tbn_formats::scene_from_mesh("two-tori", scene_mesh);
    tbn_formats::write_gltf_without_tangents(&scene, &dir.path().join("two.glb")).unwrap();
    let out = Command::new(fixtures::tbn_exe())
        .args(["two.glb", "out.glb", "--device", "0"])
        .env("TBN_DEVICE_MEMORY", budget.to_string())
        .current_dir(dir.path())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("smaller chunks instead"), "{stderr}");
    assert!(String::from_utf8_lossy(&out.stdout).contains("on gpu"));
}
