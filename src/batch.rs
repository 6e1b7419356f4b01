//! Batch runs (`tbn A.obj B.gltf DIR --out-dir OUT`): every input file, and every mesh file in
//! the input folders, becomes `OUT/<name>.glb`. Files are processed in parallel (rayon); they
//! share one Vulkan device, whose queue takes one mesh at a time. A bad file is reported and
//! the others go on; a summary table ends the run. Progress bars go to stderr, only on a terminal.

use crate::{
    check_not_input, compute_scene_on, effective_backend, one_line, open_gpu, verify, Backend,
    RunArgs,
};
use anyhow::bail;
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use serde_json::json;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Mutex;
use std::time::{Duration, Instant};
use tbn::gpu::Gpu;
use tbn::Error;

/// Meshes at least this large get a spinner of their own while they compute.
const SPINNER_TRIANGLES: usize = 2_000_000;

/// A spinner on stderr for a large mesh (hidden for small ones and when stderr is not a
/// terminal).
pub fn spinner_for(triangles: usize, path: &Path) -> ProgressBar {
    if triangles < SPINNER_TRIANGLES {
        return ProgressBar::hidden();
    }
    let spinner = ProgressBar::new_spinner();
    spinner.set_message(format!("{}: {triangles} triangles", path.display()));
    spinner.enable_steady_tick(Duration::from_millis(120));
    spinner
}

/// One input and the file it becomes.
struct Job {
    input: PathBuf,
    output: PathBuf,
}

/// What happened to one job.
struct Row {
    input: PathBuf,
    output: PathBuf,
    outcome: Result<Done, String>,
}

struct Done {
    stats: tbn::Stats,
    milliseconds: f64,
    backend: &'static str,
    mismatch: bool,
}

fn is_mesh(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| ["obj", "gltf", "glb"].contains(&e.to_ascii_lowercase().as_str()))
}

/// Mesh files under `dir`, sorted, with their paths relative to it.
fn mesh_files(dir: &Path) -> anyhow::Result<Vec<PathBuf>> {
    let mut found = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(folder) = stack.pop() {
        let entries = std::fs::read_dir(&folder).map_err(|e| Error::io(&folder, e))?;
        for entry in entries {
            let path = entry.map_err(|e| Error::io(&folder, e))?.path();
            if path.is_dir() {
                stack.push(path);
            } else if is_mesh(&path) {
                found.push(path);
            }
        }
    }
    found.sort();
    Ok(found)
}

fn jobs(paths: &[PathBuf], out_dir: &Path) -> anyhow::Result<Vec<Job>> {
    if paths.is_empty() {
        bail!(Error::Usage(
            "--out-dir needs inputs: tbn A.obj B.gltf DIR --out-dir OUT".into()
        ));
    }
    let mut jobs = Vec::new();
    for path in paths {
        if path.is_dir() {
            for file in mesh_files(path)? {
                let relative = file.strip_prefix(path).unwrap_or(&file);
                jobs.push(Job {
                    output: out_dir.join(relative).with_extension("glb"),
                    input: file,
                });
            }
        } else if path.exists() {
            let name = path.file_name().unwrap_or(path.as_os_str());
            jobs.push(Job {
                output: out_dir.join(name).with_extension("glb"),
                input: path.clone(),
            });
        } else {
            bail!(Error::Usage(format!(
                "{}: no such file or folder",
                path.display()
            )));
        }
    }
    if jobs.is_empty() {
        bail!(Error::Usage(
            "no .obj, .gltf or .glb files in the inputs".into()
        ));
    }
    let mut outputs: Vec<(&Path, &Path)> = jobs
        .iter()
        .map(|j| (j.output.as_path(), j.input.as_path()))
        .collect();
    outputs.sort();
    for pair in outputs.windows(2) {
        if pair[0].0 == pair[1].0 {
            bail!(Error::Usage(format!(
                "{} and {} would both write {}",
                pair[0].1.display(),
                pair[1].1.display(),
                pair[0].0.display()
            )));
        }
    }
    Ok(jobs)
}

fn process(
    args: &RunArgs,
    backend: Backend,
    job: &Job,
    gpu: Result<&Mutex<Gpu>, String>,
) -> anyhow::Result<Done> {
    let started = Instant::now();
    check_not_input(&job.input, &job.output)?;
    let scene = tbn::io::load(&job.input, &args.limits.limits())?;
    let algorithm = tbn::Algorithm::from(args.algorithm);
    let computed = match gpu {
        // The device's queue takes one mesh at a time; loading and writing run in parallel.
        Ok(gpu) => {
            let gpu = gpu.lock().unwrap_or_else(|poisoned| poisoned.into_inner());
            compute_scene_on(&scene, algorithm, backend, Ok(&gpu))?
        }
        Err(reason) => compute_scene_on(&scene, algorithm, backend, Err(reason))?,
    };
    let mismatch = if args.verify && computed.backend == "gpu" {
        match verify(&scene, algorithm, &computed.results) {
            Ok(_) => false,
            Err(e) if matches!(e.downcast_ref::<Error>(), Some(Error::Mismatch(_))) => true,
            Err(e) => return Err(e),
        }
    } else {
        false
    };
    if let Some(parent) = job.output.parent() {
        std::fs::create_dir_all(parent).map_err(|e| Error::io(parent, e))?;
    }
    tbn::io::write_gltf(&scene, &computed.results, &job.output)?;
    let mut stats = tbn::Stats::default();
    for r in &computed.results {
        stats += r.stats;
    }
    Ok(Done {
        stats,
        milliseconds: started.elapsed().as_secs_f64() * 1e3,
        backend: computed.backend,
        mismatch,
    })
}

/// `tbn INPUTS... --out-dir OUT`.
pub fn run(args: &RunArgs, out_dir: &Path) -> anyhow::Result<ExitCode> {
    let started = Instant::now();
    let jobs = jobs(&args.paths, out_dir)?;
    std::fs::create_dir_all(out_dir).map_err(|e| Error::io(out_dir, e))?;
    let algorithm = tbn::Algorithm::from(args.algorithm);
    let backend = effective_backend(args);
    let gpu = match backend {
        Backend::Cpu => Err(String::new()),
        backend => match open_gpu(&args.device, algorithm) {
            Ok(gpu) => Ok(Mutex::new(gpu)),
            Err(e) if backend == Backend::Auto => Err(e.to_string()),
            Err(e) => return Err(e.into()),
        },
    };
    let bar = if jobs.len() > 1 && !args.quiet && !args.json {
        ProgressBar::new(jobs.len() as u64)
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} files, {elapsed} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let rows: Vec<Row> = jobs
        .par_iter()
        .map(|job| {
            let outcome = process(args, backend, job, gpu.as_ref().map_err(Clone::clone))
                .map_err(|e| one_line(&e));
            bar.inc(1);
            if let Some(name) = job.input.file_name() {
                bar.set_message(name.to_string_lossy().into_owned());
            }
            Row {
                input: job.input.clone(),
                output: job.output.clone(),
                outcome,
            }
        })
        .collect();
    bar.finish_and_clear();
    let failed = rows.iter().filter(|r| r.outcome.is_err()).count();
    let mismatched = rows
        .iter()
        .filter(|r| r.outcome.as_ref().is_ok_and(|d| d.mismatch))
        .count();
    let total_ms = started.elapsed().as_secs_f64() * 1e3;
    let mut stdout = std::io::stdout().lock();
    if args.json {
        let files: Vec<_> = rows
            .iter()
            .map(|r| match &r.outcome {
                Ok(d) => json!({
                    "input": r.input.display().to_string(),
                    "output": r.output.display().to_string(),
                    "ok": true,
                    "backend": d.backend,
                    "triangles": d.stats.triangles,
                    "vertices_in": d.stats.vertices_in,
                    "vertices_out": d.stats.vertices_out,
                    "split_vertices": d.stats.split_vertices,
                    "fallback_vertices": d.stats.fallback_vertices,
                    "degenerate_faces": d.stats.degenerate_faces,
                    "milliseconds": d.milliseconds,
                    "verify_mismatch": d.mismatch,
                }),
                Err(e) => json!({
                    "input": r.input.display().to_string(),
                    "ok": false,
                    "error": e,
                }),
            })
            .collect();
        let report = json!({
            "algorithm": algorithm.name(),
            "files": files,
            "failed": failed,
            "total_milliseconds": total_ms,
        });
        writeln!(stdout, "{}", serde_json::to_string_pretty(&report)?)?;
    } else if !args.quiet {
        if let Err(reason) = &gpu {
            if backend == Backend::Auto {
                eprintln!("tbn: warning: {reason}; used the CPU");
            }
        }
        summary(&mut stdout, &rows, algorithm, total_ms)?;
    }
    for row in &rows {
        if let Err(e) = &row.outcome {
            eprintln!("tbn: {e}");
        }
    }
    Ok(if failed > 0 {
        ExitCode::from(2)
    } else if mismatched > 0 {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
}

fn summary(
    out: &mut impl Write,
    rows: &[Row],
    algorithm: tbn::Algorithm,
    total_ms: f64,
) -> std::io::Result<()> {
    let width = rows
        .iter()
        .map(|r| r.input.display().to_string().len())
        .max()
        .unwrap_or(4)
        .max(4);
    writeln!(
        out,
        "{:<width$}  {:>10}  {:>9}  {:>8}  {:>9}  {:>9}  status ({})",
        "file",
        "triangles",
        "vertices",
        "split",
        "fallbacks",
        "ms",
        algorithm.name()
    )?;
    let (mut triangles, mut vertices, mut split, mut fallbacks) = (0, 0, 0, 0);
    for row in rows {
        let name = row.input.display().to_string();
        match &row.outcome {
            Ok(d) => {
                triangles += d.stats.triangles;
                vertices += d.stats.vertices_out;
                split += d.stats.split_vertices;
                fallbacks += d.stats.fallback_vertices;
                writeln!(
                    out,
                    "{name:<width$}  {:>10}  {:>9}  {:>8}  {:>9}  {:>9.1}  {}{}",
                    d.stats.triangles,
                    d.stats.vertices_out,
                    d.stats.split_vertices,
                    d.stats.fallback_vertices,
                    d.milliseconds,
                    if d.mismatch { "VERIFY MISMATCH" } else { "ok" },
                    format_args!(" ({}) -> {}", d.backend, row.output.display()),
                )?;
            }
            Err(_) => writeln!(
                out,
                "{name:<width$}  {:>10}  {:>9}  {:>8}  {:>9}  {:>9}  FAILED (see below)",
                "-", "-", "-", "-", "-"
            )?,
        }
    }
    let failed = rows.iter().filter(|r| r.outcome.is_err()).count();
    writeln!(
        out,
        "{:<width$}  {triangles:>10}  {vertices:>9}  {split:>8}  {fallbacks:>9}  {total_ms:>9.1}  {} ok, {failed} failed",
        format!("{} files", rows.len()),
        rows.len() - failed
    )
}
