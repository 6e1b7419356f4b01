//! `--verify`: the GPU results against the CPU reference, within the documented tolerance
//! (`docs/architecture.md`, "Verifying on hardware").

use crate::backend::{cpu_results, simulated_gpu_ulps, Computed};
use crate::report::Verification;
use anyhow::bail;
use tbn::Tangents;
use tbn_formats::Scene;

/// The documented `--verify` tolerance on a software device (IEEE division and square root, as
/// the CPU's): largest tangent angle between the backends.
const VERIFY_MAX_DEGREES: f64 = 0.001;

/// The tolerance on a device that rounds division and square root its own way (any hardware,
/// or `TBN_SIMULATE_GPU_ULPS`): MikkTSpace's sums amplify those few ULP where face directions
/// nearly cancel (0.014 degrees at most at 4 ULP on a 1M-triangle noisy grid); splits and w
/// must still agree exactly.
const VERIFY_HARDWARE_MAX_DEGREES: f64 = 0.1;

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
    computed: &Computed,
) -> anyhow::Result<Verification> {
    let gpu = &computed.results;
    let simulated_gpu_ulps = simulated_gpu_ulps()?;
    let tolerance = if computed.software_device && simulated_gpu_ulps == 0 {
        VERIFY_MAX_DEGREES
    } else {
        VERIFY_HARDWARE_MAX_DEGREES
    };
    let (cpu, _) = cpu_results(scene, algorithm)?;
    let (mut max_angle, mut max_length_error, mut w_mismatches, mut split_mismatches) =
        (0f64, 0f64, 0usize, 0usize);
    // Morph targets' tangent displacements: the same bits on a software device, otherwise
    // within the difference two tangents `tolerance` apart can make (a chord of that angle,
    // once for the base and once for the morphed tangent).
    let displacement_limit = if tolerance == VERIFY_MAX_DEGREES {
        0.0
    } else {
        4.0 * (tolerance.to_radians() / 2.0).sin()
    };
    let same_targets = |a: &Tangents, b: &Tangents| {
        a.morph_targets.len() == b.morph_targets.len()
            && a.morph_targets
                .iter()
                .zip(&b.morph_targets)
                .all(|pair| match pair {
                    (None, None) => true,
                    (Some(a), Some(b)) => {
                        a.len() == b.len()
                            && a.iter().zip(b).all(|(a, b)| {
                                let d = [0, 1, 2].map(|k| f64::from(a[k]) - f64::from(b[k]));
                                d[0].hypot(d[1]).hypot(d[2]) <= displacement_limit
                            })
                    }
                    _ => false,
                })
    };
    let mut identical = 0usize;
    let mut beyond_exact = 0usize;
    let mut total = 0usize;
    for (c, g) in cpu.iter().zip(gpu) {
        if c.indices != g.indices || c.source != g.source || !same_targets(c, g) {
            split_mismatches += 1;
        }
        for (a, b) in c.tangents.iter().zip(&g.tangents) {
            total += 1;
            identical += usize::from(a.map(f32::to_bits) == b.map(f32::to_bits));
            let angle = tbn::angle_degrees(*a, *b);
            max_angle = max_angle.max(angle);
            beyond_exact += usize::from(angle > VERIFY_MAX_DEGREES);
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
        vertices_beyond_software_tolerance: beyond_exact,
        tolerance_degrees: tolerance,
        simulated_gpu_ulps,
    };
    if max_angle > tolerance || w_mismatches > 0 || split_mismatches > 0 {
        eprintln!("tbn: verify: {}", serde_json::to_string(&report)?);
        bail!(Mismatch(format!(
            "GPU and CPU differ: max angle {max_angle:.6} degrees, {w_mismatches} w mismatches, {split_mismatches} primitives split differently"
        )));
    }
    Ok(report)
}
