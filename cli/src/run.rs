//! `tbn INPUT OUTPUT`: load, compute on the chosen backend, optionally verify, write, report.

use crate::args::{Backend, RunArgs};
use crate::backend::{compute_scene, cpu_results, effective_backend, Ran};
use crate::report::{RunReport, Timings, Verification};
use crate::stdout;
use anyhow::bail;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;
use tbn::{Error, Tangents};
use tbn_formats::Scene;

/// Refuses an output that is not `.glb` or `.gltf`, or that is the input file itself (the
/// files the input names are checked once it is loaded, and again as it is written).
pub(crate) fn check_output_name(input: &Path, output: &Path) -> anyhow::Result<()> {
    let extension = output
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    if extension != "glb" && extension != "gltf" {
        bail!(Error::Usage(format!(
            "{}: the output must end in .glb or .gltf",
            output.display()
        )));
    }
    let input_file: Vec<_> = tbn_formats::FileId::of(input).into_iter().collect();
    tbn_formats::check_output(output, &input_file)?;
    Ok(())
}

pub(crate) fn run(args: &RunArgs) -> anyhow::Result<ExitCode> {
    if let Some(out_dir) = &args.out_dir {
        return crate::batch::run(args, out_dir);
    }
    let started = Instant::now();
    // Which backend auto means (it asks the Vulkan loader) is found while the file loads.
    let (scene, backend) = std::thread::scope(|scope| {
        // No thread to be had (a tight address-space limit): one after the other.
        let probe = std::thread::Builder::new()
            .spawn_scoped(scope, || effective_backend(args))
            .ok();
        let scene = load_input(args);
        let backend = match probe {
            Some(probe) => probe.join().unwrap_or(args.backend),
            None => effective_backend(args),
        };
        (scene, backend)
    });
    let (scene, output) = scene?;
    let (backend, verify_gpu, demo_note) = demo_backend(args, backend);
    let loaded = Instant::now();
    let algorithm = args.algorithm;
    let triangles: usize = scene
        .primitives
        .iter()
        .map(|p| p.mesh.triangle_count())
        .sum();
    let spinner = crate::batch::spinner_for(triangles, &scene.path);
    let computed_scene = compute_scene(&scene, algorithm, backend, &args.device)?;
    spinner.set_message(format!("{}: writing", scene.path.display()));
    let computed = Instant::now();
    let verification = match (verify_gpu, computed_scene.backend) {
        (false, _) => None,
        (true, Ran::Gpu) => Some(verify(&scene, algorithm, &computed_scene.results)?),
        (true, _) => bail!(Error::Usage(format!(
            "--verify needs the GPU backend ({})",
            computed_scene.notes.join("; ")
        ))),
    };
    let verified = Instant::now();
    let results = &computed_scene.results;
    let mut warnings = scene.warnings.clone();
    warnings.extend(computed_scene.notes.iter().cloned());
    warnings.extend(demo_note);
    let input = scene.path.display().to_string();
    let generated_normals = scene
        .primitives
        .iter()
        .filter(|p| p.normals_generated)
        .count();
    warnings.extend(tbn_formats::write_gltf_consuming(
        scene,
        results,
        &output,
        args.tangent_format.into(),
    )?);
    let written = Instant::now();
    spinner.finish_and_clear();

    let mut total = tbn::Stats::default();
    for r in results {
        total += r.stats;
    }
    let ms = |a: Instant, b: Instant| (b - a).as_secs_f64() * 1e3;
    let report = RunReport {
        input,
        output: output.display().to_string(),
        algorithm: algorithm.name(),
        backend: computed_scene.backend,
        device: computed_scene.device,
        primitives: results.len(),
        totals: total,
        generated_normals,
        timings_ms: Timings {
            load: ms(started, loaded),
            compute: ms(loaded, computed),
            verify: ms(computed, verified),
            write: ms(verified, written),
            gpu: computed_scene.gpu_timings,
            total: ms(started, written),
        },
        verify: verification,
        warnings,
    };
    let mut stdout = stdout();
    if args.json {
        writeln!(stdout, "{}", serde_json::to_string_pretty(&report)?)?;
    } else {
        // --quiet silences information, not warnings.
        for warning in &report.warnings {
            eprintln!("tbn: warning: {}", tbn_formats::printable(warning, 2000));
        }
    }
    if !args.json && !args.quiet {
        writeln!(stdout, "{}", report.summary())?;
    }
    Ok(ExitCode::SUCCESS)
}

/// The backend and `--verify` of this run. With no input and no backend named, the demo shows
/// the Vulkan path whenever any Vulkan driver is installed (lavapipe included), verified
/// against the CPU as `--verify` does; with none it runs on the CPU and says why.
fn demo_backend(args: &RunArgs, backend: Backend) -> (Backend, bool, Option<String>) {
    let demo = args.paths.is_empty() && args.backend == Backend::Auto && args.device.is_none();
    if !demo {
        return (backend, args.verify, None);
    }
    match tbn::gpu::list_devices() {
        Ok(devices) if !devices.is_empty() => (Backend::Gpu, true, None),
        Ok(_) => (
            Backend::Cpu,
            args.verify,
            Some("the demo ran on the CPU: the Vulkan loader lists no device (install a driver; Mesa's lavapipe runs anywhere)".into()),
        ),
        Err(error) => (
            Backend::Cpu,
            args.verify,
            Some(format!(
                "the demo ran on the CPU: no Vulkan driver ({error}; install one: Mesa's lavapipe runs anywhere)"
            )),
        ),
    }
}

/// The scene to process and where its output goes: the input, or the demo mesh without one.
fn load_input(args: &RunArgs) -> anyhow::Result<(Scene, PathBuf)> {
    Ok(match args.paths.as_slice() {
        [input, output] => {
            check_output_name(input, output)?;
            let scene = args.load_scene(input)?;
            tbn_formats::check_output(output, &scene.reads)?;
            (scene, output.clone())
        }
        [_] => bail!(Error::Usage(
            "missing OUTPUT: tbn INPUT OUTPUT.glb (see tbn --help)".into()
        )),
        [] => (
            tbn_formats::scene_from_mesh("mirrored-torus", tbn::generate::mirrored_torus(96, 48)),
            PathBuf::from("tbn-demo.glb"),
        ),
        _ => bail!(Error::Usage(
            "several inputs need --out-dir: tbn A.obj B.gltf DIR --out-dir OUT".into()
        )),
    })
}

/// The documented `--verify` tolerance: largest tangent angle between the backends.
const VERIFY_MAX_DEGREES: f64 = 0.001;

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
            max_angle = max_angle.max(tbn::tangents::angle_degrees(*a, *b));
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
        bail!(Error::Mismatch(format!(
            "GPU and CPU differ: max angle {max_angle:.6} degrees, {w_mismatches} w mismatches, {split_mismatches} primitives split differently"
        )));
    }
    Ok(report)
}
