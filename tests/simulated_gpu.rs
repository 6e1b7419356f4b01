//! `TBN_SIMULATE_GPU_ULPS`: lavapipe's divisions and square roots are IEEE's, a hardware GPU's
//! need not be (Vulkan allows 2.5 ULP for a division, and a square root is `1 / inversesqrt`).
//! The simulation moves every division and square-root result of the shaders by up to N ULP;
//! under it `--verify` must still find the CPU's splits and w everywhere and tangents within the
//! hardware tolerance, on the corpus and on generated meshes, for both algorithms. The
//! decisions (splits, groups, orientation, degenerate faces) are therefore taken from exact
//! operations or thresholds a few ULP cannot reach (docs/architecture.md, "Decisions on any conformant GPU").

mod common;
mod fixtures;

use serde_json::Value;
use std::path::Path;
use std::process::Command;

/// What a conformant device may do to a division (2.5 ULP), rounded up.
const CONFORMANT_ULPS: u32 = 3;

/// Runs `tbn input out.glb --backend gpu --verify --json` with the simulation at `ulps`;
/// returns the `verify` object, failing the test on a non-zero exit.
fn verify_simulated(dir: &Path, input: &Path, algorithm: &str, ulps: u32) -> Value {
    let out = Command::new(fixtures::tbn_exe())
        .arg(input)
        .args([
            "out.glb",
            "--overwrite",
            "--backend",
            "gpu",
            "--verify",
            "--json",
        ])
        .args(["--algorithm", algorithm])
        .current_dir(dir)
        .env("TBN_SIMULATE_GPU_ULPS", ulps.to_string())
        .env(
            "TBN_VALIDATION",
            std::env::var("TBN_VALIDATION").unwrap_or_else(|_| "core".into()),
        )
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{} ({algorithm}, {ulps} ULP): {}",
        input.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    let report: Value = serde_json::from_slice(&out.stdout).unwrap();
    let verify = report["verify"].clone();
    assert_eq!(verify["simulated_gpu_ulps"], ulps, "{verify}");
    assert_eq!(verify["w_mismatches"], 0, "{verify}");
    assert_eq!(verify["primitives_with_different_splits"], 0, "{verify}");
    assert!(
        verify["max_angle_degrees"].as_f64().unwrap()
            <= verify["tolerance_degrees"].as_f64().unwrap(),
        "{verify}"
    );
    verify
}

/// (bit-identical vertices, vertices) of a `verify` object.
fn identical_of(verify: &Value) -> (u64, u64) {
    (
        verify["bit_identical_vertices"].as_u64().unwrap(),
        verify["vertices"].as_u64().unwrap(),
    )
}

#[test]
fn the_corpus_verifies_under_simulated_gpu_rounding() {
    let Some(gpu) = common::gpu() else { return };
    drop(gpu);
    let dir = tempfile::tempdir().unwrap();
    for algorithm in ["mikktspace", "lengyel"] {
        let (mut identical, mut vertices) = (0, 0);
        for file in common::corpus_mesh_files() {
            let verify = verify_simulated(dir.path(), &file, algorithm, CONFORMANT_ULPS);
            let (i, v) = identical_of(&verify);
            identical += i;
            vertices += v;
        }
        // The simulation visibly ran: most vertices moved in their last bits.
        assert!(
            identical * 2 < vertices,
            "{algorithm}: {identical} of {vertices} vertices bit-identical"
        );
    }
}

#[test]
fn generated_meshes_verify_under_simulated_gpu_rounding() {
    let Some(gpu) = common::gpu() else { return };
    drop(gpu);
    let dir = tempfile::tempdir().unwrap();
    for (shape, triangles) in [
        ("sphere", "20000"),
        ("torus", "20000"),
        ("mirrored-grid", "20000"),
        // Noisy heights make near-opposite face directions and near-cancelling sums: the
        // decisions most exposed to rounding.
        ("noisy-grid", "200000"),
    ] {
        let mesh = dir.path().join(format!("{shape}.glb"));
        let out = fixtures::tbn(&[
            "generate".as_ref(),
            shape.as_ref(),
            "--triangles".as_ref(),
            triangles.as_ref(),
            mesh.as_os_str(),
        ]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        for algorithm in ["mikktspace", "lengyel"] {
            for ulps in [1, CONFORMANT_ULPS, 8] {
                let verify = verify_simulated(dir.path(), &mesh, algorithm, ulps);
                let (identical, vertices) = identical_of(&verify);
                assert!(
                    identical < vertices,
                    "{shape} {algorithm} {ulps} ULP: all {vertices} vertices bit-identical, so nothing was simulated"
                );
            }
        }
    }
}

#[test]
fn without_the_simulation_lavapipe_is_bit_identical() {
    let Some(gpu) = common::gpu() else { return };
    drop(gpu);
    let dir = tempfile::tempdir().unwrap();
    let input = common::corpus().join("NormalTangentMirrorTest/NormalTangentMirrorTest.glb");
    let verify = verify_simulated(dir.path(), &input, "mikktspace", 0);
    let (identical, vertices) = identical_of(&verify);
    if verify["tolerance_degrees"] == 0.001 {
        // A software device: IEEE division and square root, as the CPU's.
        assert_eq!(identical, vertices, "{verify}");
    }
}

#[test]
fn a_bad_simulation_value_is_refused_before_anything_is_written() {
    let dir = tempfile::tempdir().unwrap();
    let input = common::corpus().join("NormalTangentTest/NormalTangentTest.glb");
    for value in ["three", "-1", "99999999999"] {
        let out = Command::new(fixtures::tbn_exe())
            .arg(&input)
            .args(["out.glb", "--backend", "gpu"])
            .current_dir(dir.path())
            .env("TBN_SIMULATE_GPU_ULPS", value)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{value}: {stderr}");
        assert!(stderr.contains("TBN_SIMULATE_GPU_ULPS"), "{stderr}");
        assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
        assert!(!dir.path().join("out.glb").exists());
    }
}
