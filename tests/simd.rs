//! The CPU reference gives the same bits with every kind of vector lanes it can run: `tbn` with
//! `TBN_SIMD=baseline` (SSE2 on x86_64, NEON on aarch64) and without it (AVX2 where the CPU has
//! it) writes byte-identical files, for both algorithms, on every corpus file and on generated
//! meshes (mirror seams, pole fans, noise, several worker ranges).

mod common;
mod fixtures;

use fixtures::{stderr, tbn_exe, tbn_in};
use serde_json::Value;
use std::path::Path;
use std::process::Command;

/// Runs `tbn input output --backend cpu --algorithm algorithm --json`, with `TBN_SIMD=baseline`
/// when `baseline`; returns the written bytes and the report's `cpu_lanes`.
fn convert(input: &Path, output: &Path, algorithm: &str, baseline: bool) -> (Vec<u8>, String) {
    let mut command = Command::new(tbn_exe());
    command
        .arg(input)
        .arg(output)
        .args(["--backend", "cpu", "--algorithm", algorithm, "--json"])
        .env_remove("TBN_SIMD");
    if baseline {
        command.env("TBN_SIMD", "baseline");
    }
    let out = command.output().expect("run tbn");
    assert!(
        out.status.success(),
        "{}: {}",
        input.display(),
        stderr(&out)
    );
    let report: Value = serde_json::from_slice(&out.stdout).unwrap();
    let lanes = report["cpu_lanes"].as_str().expect("cpu_lanes").to_string();
    (std::fs::read(output).unwrap(), lanes)
}

#[test]
fn every_kind_of_cpu_lanes_writes_the_same_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let mut inputs = common::corpus_mesh_files();
    for kind in ["torus", "sphere", "noisy-grid", "mirrored-grid"] {
        let name = format!("{kind}.glb");
        let out = tbn_in(
            dir.path(),
            &["generate", kind, &name, "--triangles", "60000"],
        );
        assert!(out.status.success(), "{kind}: {}", stderr(&out));
        inputs.push(dir.path().join(name));
    }
    #[cfg(target_arch = "x86_64")]
    let widest = if std::is_x86_feature_detected!("avx2") {
        "avx2"
    } else {
        "baseline"
    };
    #[cfg(not(target_arch = "x86_64"))]
    let widest = "baseline";
    if widest == "baseline" {
        eprintln!("this CPU has no wider lanes than the baseline: both runs use the baseline");
    }
    for input in &inputs {
        for algorithm in ["mikktspace", "lengyel"] {
            let (baseline, baseline_lanes) =
                convert(input, &dir.path().join("baseline.glb"), algorithm, true);
            let (wide, wide_lanes) = convert(input, &dir.path().join("wide.glb"), algorithm, false);
            assert_eq!(baseline_lanes, "baseline");
            assert_eq!(wide_lanes, widest);
            assert!(
                baseline == wide,
                "{} ({algorithm}): the {widest} lanes wrote other bytes than the baseline",
                input.display()
            );
        }
    }
}
