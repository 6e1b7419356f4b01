//! Injected Vulkan failures (device lost, out of memory) at every allocation, the submit and the
//! wait: one clear error, a device that still works afterwards, a clean teardown under the
//! validation layers, and no output file from the command line.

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
        .compute(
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
                match gpu.compute(&mesh, Algorithm::Mikktspace, "torus", &overrides) {
                    // Past the last allocation of a run the fault never fires.
                    Ok(_) => assert!(
                        point == FaultPoint::Allocation && nth >= 9,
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
                        assert_eq!(
                            matches!(error, tbn::Error::GpuOutOfMemory(_)),
                            oom,
                            "{text}"
                        );
                    }
                }
                common::assert_no_validation_messages(&gpu);
                // The device is still usable and gives the same bits.
                let (again, _) = gpu
                    .compute(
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
    assert!(injected >= 2 * (9 + 15 + 4), "{injected} faults fired");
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
    let output = Command::new(env!("CARGO_BIN_EXE_tbn"))
        .args(["quad.obj", "out.glb", "--backend", backend, "--json"])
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
