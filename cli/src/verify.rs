//! `--verify`: the GPU results against the CPU reference, within the documented tolerance.

use crate::backend::cpu_results;
use crate::report::Verification;
use anyhow::bail;
use tbn::Tangents;
use tbn_formats::Scene;

/// The documented `--verify` tolerance: largest tangent angle between the backends.
const VERIFY_MAX_DEGREES: f64 = 0.001;

/// GPU results that differ from the CPU reference beyond the tolerance: exit code 1.
#[derive(Debug)]
pub(crate) struct Mismatch(String);

impl std::fmt::Display for Mismatch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "verification failed: {}", self.0)
    }
}

impl std::error::Error for Mismatch {}

/// Compares GPU results with the CPU reference; `Err(Mismatch)` beyond the tolerance.
pub(crate) fn verify(
    scene: &Scene,
    algorithm: tbn::Algorithm,
    gpu: &[Tangents],
) -> anyhow::Result<Verification> {
    let (cpu, _) = cpu_results(scene, algorithm)?;
    let (mut max_angle, mut max_length_error, mut w_mismatches, mut split_mismatches) =
        (0f64, 0f64, 0usize, 0usize);
    let target_bits = |t: &Tangents| -> Vec<Option<Vec<[u32; 3]>>> {
        t.morph_targets
            .iter()
            .map(|d| {
                d.as_ref()
                    .map(|d| d.iter().map(|v| v.map(f32::to_bits)).collect())
            })
            .collect()
    };
    let mut identical = 0usize;
    let mut total = 0usize;
    for (c, g) in cpu.iter().zip(gpu) {
        if c.indices != g.indices || c.source != g.source || target_bits(c) != target_bits(g) {
            split_mismatches += 1;
        }
        for (a, b) in c.tangents.iter().zip(&g.tangents) {
            total += 1;
            identical += usize::from(a.map(f32::to_bits) == b.map(f32::to_bits));
            max_angle = max_angle.max(tbn::angle_degrees(*a, *b));
            let length = (b[0] as f64).hypot(b[1] as f64).hypot(b[2] as f64);
            max_length_error = max_length_error.max((length - 1.0).abs());
            w_mismatches += usize::from(a[3] != b[3]);
        }
    }
    let report = Verification {
        max_angle_degrees: max_angle,
        max_length_error,
        w_mismatches,
        primitives_with_different_splits: split_mismatches,
        bit_identical_vertices: identical,
        vertices: total,
        tolerance_degrees: VERIFY_MAX_DEGREES,
    };
    if max_angle > VERIFY_MAX_DEGREES || w_mismatches > 0 || split_mismatches > 0 {
        eprintln!("tbn: verify: {}", serde_json::to_string(&report)?);
        bail!(Mismatch(format!(
            "GPU and CPU differ: max angle {max_angle:.6} degrees, {w_mismatches} w mismatches, {split_mismatches} primitives split differently"
        )));
    }
    Ok(report)
}
