//! `tbn INPUT OUTPUT`: load, compute on the chosen backend, optionally verify, write, report.

use crate::args::{check_output_name, Backend, RunArgs};
use crate::backend::{compute_scene, effective_backend, Ran};
use crate::report::{RunReport, Timings};
use crate::verify::verify;
use anyhow::bail;
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;
use tbn::Error;
use tbn_formats::Scene;

pub(crate) fn run(args: &RunArgs) -> anyhow::Result<ExitCode> {
    let started = Instant::now();
    // Which backend auto means (it asks the Vulkan loader) is found while the file loads.
    let (scene, backend) = std::thread::scope(|scope| {
        // Under an address-space limit, one after the other: the load's allocations could take
        // the room a starting thread's signal stack needs, which aborts the process.
        let probe = tbn::address_space_limit()
            .is_none()
            .then(|| {
                std::thread::Builder::new()
                    .spawn_scoped(scope, || effective_backend(args))
                    .ok()
            })
            .flatten();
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
    let spinner = crate::progress::spinner_for(triangles, &scene.path);
    let computed_scene = compute_scene(&scene, algorithm, backend, &args.device)?;
    spinner.set_message(format!("{}: writing", scene.path.display()));
    let computed = Instant::now();
    let verification = match (verify_gpu, computed_scene.backend) {
        (false, _) => None,
        (true, Ran::Gpu) => Some(verify(&scene, algorithm, &computed_scene)?),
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
        cpu_lanes: tbn::cpu_lanes(),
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
    let mut stdout = crate::output::stdout();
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
