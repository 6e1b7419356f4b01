//! Batch runs (`tbn A.obj B.gltf DIR --out-dir OUT`): every input file, and every mesh file in
//! the input folders, becomes `OUT/<name>.glb`. Files are processed in parallel (rayon); they
//! share one Vulkan device, whose queue takes one mesh at a time. A bad file is reported and
//! the others go on; a summary table ends the run. Progress bars go to stderr, only on a terminal.

use crate::args::check_output_name;
use crate::args::{Backend, RunArgs};
use crate::backend::{compute_scene_on, effective_backend, open_gpu, simulated_gpu_ulps, Ran};
use crate::output::one_line;
use crate::verify::verify;
use anyhow::bail;
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use serde_json::json;
use std::collections::HashSet;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Mutex;
use std::time::Instant;
use tbn::gpu::Gpu;
use tbn::Error;
use tbn_formats::FileId;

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
    backend: Ran,
    mismatch: bool,
}

fn is_mesh(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| ["obj", "gltf", "glb"].contains(&e.to_ascii_lowercase().as_str()))
}

/// What the walk of the input folders found.
struct Walk {
    jobs: Vec<Job>,
    /// Links that lead out of their input folder, which the walk does not follow.
    outside_links: Vec<PathBuf>,
}

/// Mesh files under `root`, sorted, found without recursion (any depth) and each once: a
/// folder or file reached twice (links, loops) is taken the first time only, links that lead
/// out of `root` are not followed, and the folder `skip` (the output folder) is left out.
fn mesh_files(
    root: &Path,
    skip: Option<FileId>,
    seen: &mut HashSet<FileId>,
    outside_links: &mut Vec<PathBuf>,
) -> anyhow::Result<Vec<PathBuf>> {
    let canonical_root = root
        .canonicalize()
        .map_err(|e| tbn_formats::Error::io(root, e))?;
    let mut found = Vec::new();
    let mut stack = vec![root.to_path_buf()];
    if let Some(id) = FileId::of(root) {
        seen.insert(id);
    }
    while let Some(folder) = stack.pop() {
        let entries = std::fs::read_dir(&folder).map_err(|e| tbn_formats::Error::io(&folder, e))?;
        for entry in entries {
            let entry = entry.map_err(|e| tbn_formats::Error::io(&folder, e))?;
            let path = entry.path();
            let file_type = entry
                .file_type()
                .map_err(|e| tbn_formats::Error::io(&path, e))?;
            if file_type.is_symlink() {
                match path.canonicalize() {
                    Ok(target) if target.starts_with(&canonical_root) => {}
                    // One leading out is said once, at the end; a dangling one is no mesh.
                    Ok(_) => {
                        outside_links.push(path);
                        continue;
                    }
                    Err(_) => continue,
                }
            }
            let Ok(metadata) = std::fs::metadata(&path) else {
                continue;
            };
            let id = FileId::from(&metadata);
            if metadata.is_dir() {
                if Some(id) != skip && seen.insert(id) {
                    stack.push(path);
                }
            } else if is_mesh(&path) && seen.insert(id) {
                found.push(path);
            }
        }
    }
    found.sort();
    Ok(found)
}

fn jobs(paths: &[PathBuf], out_dir: &Path) -> anyhow::Result<Walk> {
    if paths.is_empty() {
        bail!(Error::Usage(
            "--out-dir needs inputs: tbn A.obj B.gltf DIR --out-dir OUT".into()
        ));
    }
    let skip = FileId::of(out_dir);
    let mut seen = HashSet::new();
    let mut outside_links = Vec::new();
    let mut jobs = Vec::new();
    for path in paths {
        if path.is_dir() {
            for file in mesh_files(path, skip, &mut seen, &mut outside_links)? {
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
    Ok(Walk {
        jobs,
        outside_links,
    })
}

fn process(
    args: &RunArgs,
    backend: Backend,
    job: &Job,
    gpu: Result<&Mutex<Gpu>, String>,
    inputs: &HashSet<FileId>,
) -> anyhow::Result<Done> {
    let started = Instant::now();
    check_output_name(&job.input, &job.output)?;
    // No output of the batch may replace any of its inputs, nor anything this input reads.
    if FileId::of(&job.output).is_some_and(|id| inputs.contains(&id)) {
        bail!(Error::Usage(format!(
            "{}: refusing to overwrite the input of another file of the batch",
            job.output.display()
        )));
    }
    let scene = args.load_scene(&job.input)?;
    tbn_formats::check_output(&job.output, &scene.reads)?;
    for warning in &scene.warnings {
        eprintln!("tbn: warning: {}", tbn_formats::printable(warning, 2000));
    }
    let algorithm = args.algorithm;
    let computed = match gpu {
        // The device's queue takes one mesh at a time; loading and writing run in parallel.
        Ok(gpu) => {
            let gpu = gpu.lock().unwrap_or_else(|poisoned| poisoned.into_inner());
            compute_scene_on(&scene, algorithm, backend, Ok(&gpu))?
        }
        Err(reason) => compute_scene_on(&scene, algorithm, backend, Err(reason))?,
    };
    let mismatch = if args.verify && computed.backend == Ran::Gpu {
        match verify(&scene, algorithm, &computed) {
            Ok(_) => false,
            Err(e) if e.downcast_ref::<crate::verify::Mismatch>().is_some() => true,
            Err(e) => return Err(e),
        }
    } else {
        false
    };
    if let Some(parent) = job.output.parent() {
        std::fs::create_dir_all(parent).map_err(|e| tbn_formats::Error::io(parent, e))?;
    }
    tbn_formats::write_gltf_consuming(
        scene,
        &computed.results,
        &job.output,
        args.tangent_format.into(),
    )?;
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
    let Walk {
        jobs,
        outside_links,
    } = jobs(&args.paths, out_dir)?;
    let inputs: HashSet<FileId> = jobs.iter().filter_map(|j| FileId::of(&j.input)).collect();
    let simulated_ulps = simulated_gpu_ulps()?;
    let created = first_missing_folder(out_dir);
    // Each worker's first allocation happens here, not inside a file's job.
    crate::threads::touch_worker_heaps();
    std::fs::create_dir_all(out_dir).map_err(|e| tbn_formats::Error::io(out_dir, e))?;
    let algorithm = args.algorithm;
    let backend = effective_backend(args);
    let gpu = match backend {
        Backend::Cpu => Err(String::new()),
        backend => match open_gpu(&args.device, algorithm, simulated_ulps) {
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
            let outcome = process(
                args,
                backend,
                job,
                gpu.as_ref().map_err(Clone::clone),
                &inputs,
            )
            .map_err(|e| tbn_formats::printable(&one_line(&e), 2000));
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
    if failed == rows.len() {
        if let Some(folder) = &created {
            remove_empty_folders(folder);
        }
    }
    // Errors first, on stderr: a closed or full stdout must not hide them or the exit code.
    if !outside_links.is_empty() {
        eprintln!(
            "tbn: warning: did not follow {} link(s) leading out of the input folders, such as {}",
            outside_links.len(),
            tbn_formats::printable(&outside_links[0].display().to_string(), 200)
        );
    }
    for row in &rows {
        if let Err(e) = &row.outcome {
            eprintln!("tbn: {e}");
        }
    }
    let printed = report(args, &gpu, backend, &rows, algorithm, failed, total_ms);
    let code = if failed > 0 {
        ExitCode::from(2)
    } else if mismatched > 0 {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    };
    match printed {
        Ok(()) => Ok(code),
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(code),
        Err(e) => {
            eprintln!("tbn: {e}");
            Ok(ExitCode::from(2))
        }
    }
}

/// The summary (or the JSON report) on stdout.
fn report(
    args: &RunArgs,
    gpu: &Result<Mutex<Gpu>, String>,
    backend: Backend,
    rows: &[Row],
    algorithm: tbn::Algorithm,
    failed: usize,
    total_ms: f64,
) -> std::io::Result<()> {
    let mut stdout = crate::output::stdout();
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
        if let Err(reason) = gpu {
            if backend == Backend::Auto {
                eprintln!("tbn: warning: {reason}; used the CPU");
            }
        }
        summary(&mut stdout, rows, algorithm, total_ms)?;
    }
    stdout.flush()
}

/// The outermost folder of `path` that does not exist yet (what `create_dir_all` will create).
fn first_missing_folder(path: &Path) -> Option<PathBuf> {
    let mut missing = None;
    for ancestor in path.ancestors() {
        if ancestor.as_os_str().is_empty() || std::fs::symlink_metadata(ancestor).is_ok() {
            break;
        }
        missing = Some(ancestor.to_path_buf());
    }
    missing
}

/// Removes `folder` and the folders inside it if none holds a file (a batch that wrote
/// nothing leaves no output folder it created).
fn remove_empty_folders(folder: &Path) {
    let mut folders = vec![folder.to_path_buf()];
    let mut index = 0;
    while index < folders.len() {
        if let Ok(entries) = std::fs::read_dir(&folders[index]) {
            for entry in entries.flatten() {
                if entry.file_type().is_ok_and(|t| t.is_dir()) {
                    folders.push(entry.path());
                }
            }
        }
        index += 1;
    }
    // Deepest first; a folder that still holds something stays.
    for folder in folders.iter().rev() {
        let _ = std::fs::remove_dir(folder);
    }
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
