//! `tbn compare`: the TANGENTs of two files with the same triangles, corner by corner.

use anyhow::bail;
use serde_json::json;
use std::io::Write;
use std::path::Path;
use std::process::ExitCode;
use tbn::Error;
use tbn_formats::{Limits, Scene};

/// One primitive's label, corner positions and corner tangents (index order).
/// A primitive's label, corner positions and corner tangents (`None` without a float `VEC4`
/// `TANGENT`).
type Corners = (String, Vec<[f32; 3]>, Option<Vec<[f32; 4]>>);

/// Per-corner positions and tangents of every triangle primitive of a glTF file, in index
/// order, one entry per primitive of the document (mesh by mesh): primitives that share their
/// accessors with another are listed each time, as the file has them.
fn corner_tangents(scene: &Scene) -> Vec<Corners> {
    let corners = |p: &tbn_formats::ScenePrimitive, label: String| -> Corners {
        let positions = p.mesh.indices.iter().map(|&i| p.mesh.positions[i as usize]);
        let tangents = p.tangents.as_ref().map(|tangents| {
            p.mesh
                .indices
                .iter()
                .map(|&i| tangents[i as usize])
                .collect()
        });
        (label, positions.collect(), tangents)
    };
    let mut listed: Vec<(usize, usize, Corners)> = scene
        .primitives
        .iter()
        .map(|p| (p.mesh_index, p.primitive_index, corners(p, p.label.clone())))
        .collect();
    listed.extend(scene.copies.iter().map(|copy| {
        let label = format!(
            "mesh {} primitive {} (the accessors of {})",
            copy.mesh_index, copy.primitive_index, scene.primitives[copy.of].label
        );
        let entry = corners(&scene.primitives[copy.of], label);
        (copy.mesh_index, copy.primitive_index, entry)
    }));
    listed.sort_by_key(|(mesh, primitive, _)| (*mesh, *primitive));
    listed.into_iter().map(|(_, _, corners)| corners).collect()
}

/// What `tbn compare` holds two files to.
#[derive(Clone, Copy)]
pub(crate) struct CompareLimits {
    /// Largest angle (degrees) between corresponding tangents.
    pub(crate) max_angle: f64,
    /// Smallest share of corners (percent) whose w agrees.
    pub(crate) min_w_agreement: f64,
    /// Whether corresponding corners must be at the same position.
    pub(crate) check_positions: bool,
}

pub(crate) fn compare(
    a: &Path,
    b: &Path,
    tolerance: &CompareLimits,
    as_json: bool,
    limits: &Limits,
) -> anyhow::Result<ExitCode> {
    let CompareLimits {
        max_angle,
        min_w_agreement,
        check_positions,
    } = *tolerance;
    let (scene_a, scene_b) = (tbn_formats::load(a, limits)?, tbn_formats::load(b, limits)?);
    let (corners_a, corners_b) = (corner_tangents(&scene_a), corner_tangents(&scene_b));
    if corners_a.len() != corners_b.len() {
        bail!(Error::Usage(format!(
            "{} has {} triangle primitives, {} has {}: not the same triangles",
            a.display(),
            corners_a.len(),
            b.display(),
            corners_b.len()
        )));
    }
    let thresholds = [0.1, 1.0, 5.0];
    let mut within = [0usize; 3];
    let (mut corners, mut w_agree) = (0usize, 0usize);
    let mut largest = (0f64, String::new(), 0usize);
    // Primitives with a TANGENT on one side only are listed, not compared.
    let mut not_compared = Vec::new();
    let mut compared = 0;
    // Corners whose tangent glTF would refuse, in each file.
    let mut invalid = [0usize; 2];
    for ((label, positions_a, tangents_a), (label_b, positions_b, tangents_b)) in
        corners_a.iter().zip(&corners_b)
    {
        let (Some(tangents_a), Some(tangents_b)) = (tangents_a, tangents_b) else {
            let missing = match (tangents_a, tangents_b) {
                (None, None) => "either file",
                (None, _) => "the first file",
                _ => "the second file",
            };
            not_compared.push(format!("{label_b}: no TANGENT in {missing}"));
            continue;
        };
        compared += 1;
        if positions_a.len() != positions_b.len() {
            bail!(Error::Usage(format!(
                "{label}: {} corners against {}: not the same triangles",
                positions_a.len(),
                positions_b.len()
            )));
        }
        let extent = positions_b
            .iter()
            .flatten()
            .fold(0f32, |m, x| m.max(x.abs()))
            .max(1e-30);
        for (c, (pa, pb)) in positions_a.iter().zip(positions_b).enumerate() {
            if check_positions && (0..3).any(|k| (pa[k] - pb[k]).abs() > 1e-5 * extent) {
                bail!(Error::Usage(format!(
                    "{label}: corner {c} is at {pa:?} in one file and {pb:?} in the other: not the same triangles"
                )));
            }
        }
        for (c, (ta, tb)) in tangents_a.iter().zip(tangents_b).enumerate() {
            // A tangent glTF refuses agrees with nothing.
            let valid = |t| tbn_formats::tangent_problem(t).is_none();
            let (valid_a, valid_b) = (valid(ta), valid(tb));
            invalid[0] += usize::from(!valid_a);
            invalid[1] += usize::from(!valid_b);
            let angle = match tbn::angle_degrees(*ta, *tb) {
                angle if valid_a && valid_b && !angle.is_nan() => angle,
                _ => 180.0,
            };
            for (count, limit) in within.iter_mut().zip(thresholds) {
                *count += usize::from(angle <= limit);
            }
            w_agree += usize::from(valid_a && valid_b && ta[3] == tb[3]);
            if angle > largest.0 || corners == 0 {
                largest = (angle, label.clone(), c);
            }
            corners += 1;
        }
    }
    if compared == 0 {
        bail!(Error::Usage(format!(
            "no triangle primitive has a float VEC4 TANGENT in both {} and {}",
            a.display(),
            b.display()
        )));
    }
    let percent = |n: usize| 100.0 * n as f64 / corners.max(1) as f64;
    let passed = largest.0 <= max_angle && percent(w_agree) >= min_w_agreement;
    let report = json!({
        "a": a.display().to_string(),
        "b": b.display().to_string(),
        "corners": corners,
        "within_0_1_degrees_percent": percent(within[0]),
        "within_1_degree_percent": percent(within[1]),
        "within_5_degrees_percent": percent(within[2]),
        "largest_angle_degrees": largest.0,
        "largest_at": { "primitive": largest.1, "corner": largest.2 },
        "w_agreement_percent": percent(w_agree),
        "w_agreeing_corners": w_agree,
        "max_angle": max_angle,
        "min_w_agreement": min_w_agreement,
        "passed": passed,
        "primitives_compared": compared,
        "invalid_tangents": { "a": invalid[0], "b": invalid[1] },
        "not_compared": not_compared,
    });
    let mut stdout = crate::output::stdout();
    if as_json {
        writeln!(stdout, "{}", serde_json::to_string_pretty(&report)?)?;
    } else {
        writeln!(
            stdout,
            "{} vs {}: {corners} corners in {compared} primitive(s)\n  within 0.1 deg: {:.2} %, within 1 deg: {:.2} %, within 5 deg: {:.2} %\n  \
             largest angle {:.4} deg ({} corner {})\n  w agrees on {w_agree}/{corners} corners ({:.2} %)\n  {}",
            a.display(),
            b.display(),
            percent(within[0]),
            percent(within[1]),
            percent(within[2]),
            largest.0,
            largest.1,
            largest.2,
            percent(w_agree),
            if passed {
                "within tolerance".to_string()
            } else {
                format!("BEYOND TOLERANCE (--max-angle {max_angle}, --min-w-agreement {min_w_agreement})")
            }
        )?;
        if invalid != [0, 0] {
            writeln!(
                stdout,
                "  invalid tangents (not unit, w not +-1, or not finite): {} in the first file, {} in the second; none agrees",
                invalid[0], invalid[1]
            )?;
        }
        for line in &not_compared {
            writeln!(stdout, "  not compared: {line}")?;
        }
    }
    Ok(if passed {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}
