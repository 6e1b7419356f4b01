//! The `tbn` command line: a thin edge over the library. Exit codes: 0 success, 1 verification
//! mismatch, 2 bad input or I/O error.

use anyhow::bail;
use clap::{Parser, Subcommand, ValueEnum};
use serde_json::json;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;
use tbn::gpu::{ContextOptions, Gpu, GpuTimings, LimitOverrides, Validation};
use tbn::io::{Limits, Scene};
use tbn::{Error, Tangents};

/// `eprintln!` that never panics: a stderr that cannot be written (`2>/dev/full`) loses the
/// message but not the exit code. Defined before the modules so that every one of them uses it.
macro_rules! eprintln {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr(), $($arg)*);
    }};
}

/// `println!` whose failure is an error naming standard output (a full disk, a closed pipe).
macro_rules! println {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        writeln!(crate::stdout(), $($arg)*)?
    }};
}

mod batch;

#[derive(Parser)]
#[command(
    name = "tbn",
    version,
    about = "Tangent frames for triangle meshes: OBJ or glTF in, glTF with TANGENT out.",
    long_about = "Tangent frames for triangle meshes: OBJ or glTF in, glTF with TANGENT out.\n\n\
                  With no arguments, tbn runs on a generated torus with mirrored UVs and writes tbn-demo.glb.",
    args_conflicts_with_subcommands = true
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    #[command(flatten)]
    run: RunArgs,
}

#[derive(Subcommand)]
enum Command {
    /// Print mesh statistics and diagnostics (mikktspace groups and seams) without writing anything.
    Info {
        input: PathBuf,
        /// Machine-readable output on stdout.
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        limits: LimitArgs,
    },
    /// List the Vulkan devices tbn can use.
    Devices,
    /// Render the mesh and its tangents to a PNG (needs a Vulkan device; lavapipe works): a
    /// 2 x 2 grid lit with the file's normal map (or a procedural bump pattern, so wrong
    /// tangents show as wrong lighting), tangents as colours, w as colour (mirrored regions
    /// orange), split vertices (yellow) and fallback tangents (magenta). The tangents come from
    /// the CPU reference (which the GPU backend matches), so the markers are exact.
    Preview {
        input: PathBuf,
        /// The PNG to write.
        #[arg(short, long)]
        output: PathBuf,
        /// Image size, WIDTHxHEIGHT (each view is a quarter).
        #[arg(long, default_value = "1024x1024", value_parser = parse_size)]
        size: (u32, u32),
        /// Camera angle around the vertical axis, degrees.
        #[arg(long, default_value_t = 35.0, allow_negative_numbers = true)]
        yaw: f32,
        /// Camera angle above the horizon, degrees.
        #[arg(long, default_value_t = 25.0, allow_negative_numbers = true)]
        pitch: f32,
        /// Tangent algorithm.
        #[arg(long, value_enum, default_value_t = Algorithm::Mikktspace)]
        algorithm: Algorithm,
        /// Vulkan device that renders: an index from `tbn devices` or part of its name.
        #[arg(long)]
        device: Option<String>,
        /// Show morph target N applied (tbn computes its tangents, and the preview blends them
        /// as an engine would), so that the tangents can be seen to follow the deformation.
        #[arg(long, value_name = "N")]
        target: Option<usize>,
        /// The weight of --target (1 is the fully morphed mesh).
        #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
        weight: f32,
        #[command(flatten)]
        limits: LimitArgs,
    },
    /// Compare the TANGENTs of two glTF files with the same triangles (tbn's output and a
    /// baker's export, say): share of corners within 0.1, 1 and 5 degrees, the largest angle
    /// and the w agreement. Exit 1 when beyond --max-angle or --min-w-agreement.
    Compare {
        /// The file to check.
        a: PathBuf,
        /// The reference.
        b: PathBuf,
        /// Largest angle (degrees) allowed between corresponding tangents.
        #[arg(long, default_value_t = 1.0)]
        max_angle: f64,
        /// Smallest share of corners (percent) whose w must agree.
        #[arg(long, default_value_t = 100.0)]
        min_w_agreement: f64,
        /// Compare corner by corner without checking that the corners' positions match: for a
        /// quantized or re-encoded copy of the same triangles, whose positions are stored in
        /// another space (KHR_mesh_quantization moves the offset and scale into the node).
        #[arg(long)]
        any_positions: bool,
        /// Machine-readable output on stdout.
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        limits: LimitArgs,
    },
    /// Write a generated test mesh (no tangents) to a .glb or .gltf file.
    Generate {
        #[arg(value_enum)]
        kind: MeshKind,
        output: PathBuf,
        /// About how many triangles (at most 100 million).
        #[arg(long, default_value_t = 100_000)]
        triangles: u64,
    },
}

#[derive(Clone, Copy, ValueEnum)]
enum MeshKind {
    /// A torus whose UVs are mirrored halfway round (mirror seams).
    Torus,
    /// A UV sphere with pole fans.
    Sphere,
    /// A flat grid with noise in z, no normals.
    NoisyGrid,
    /// A grid whose right half has mirrored UVs, no normals.
    MirroredGrid,
}

#[derive(clap::Args)]
struct RunArgs {
    /// INPUT OUTPUT: the mesh to read (.obj, .gltf, .glb) and the glTF file to write (.glb or
    /// .gltf, by extension). With --out-dir: any number of meshes and folders of meshes.
    paths: Vec<PathBuf>,
    /// Batch mode: write OUT_DIR/<name>.glb for every input (folders are searched for .obj,
    /// .gltf and .glb files), processing files in parallel on one shared device, and print a
    /// summary. One bad file is reported and the rest go on; the exit code is 2 if any failed.
    #[arg(long)]
    out_dir: Option<PathBuf>,
    /// Tangent algorithm.
    #[arg(long, value_enum, default_value_t = Algorithm::Mikktspace)]
    algorithm: Algorithm,
    /// Where the math runs: auto takes a hardware GPU when there is one and otherwise the CPU
    /// (a software Vulkan driver such as lavapipe is slower than the CPU backend; --device or
    /// --verify makes auto use it), or as named.
    #[arg(long, value_enum, default_value_t = Backend::Auto)]
    backend: Backend,
    /// Vulkan device: an index from `tbn devices` or part of its name.
    #[arg(long)]
    device: Option<String>,
    /// Run both backends and compare: exit 1 if they differ beyond the tolerance
    /// (0.001 degrees, no w mismatch, identical splits).
    #[arg(long)]
    verify: bool,
    /// Print a machine-readable report on stdout.
    #[arg(long)]
    json: bool,
    /// Print nothing but errors and warnings.
    #[arg(short, long)]
    quiet: bool,
    /// Replace the TANGENT a primitive already has. Without it an existing TANGENT is kept (its
    /// normal maps may have been baked against it), and a warning says so.
    #[arg(long)]
    overwrite: bool,
    /// Compute tangents only for primitives whose material has a normal texture (core or
    /// clearcoat), as gltfpack does. Primitives without texture coordinates never get tangents.
    #[arg(long)]
    only_normal_mapped: bool,
    /// The texture coordinates the tangents follow, TEXCOORD_<N>, for every primitive. Without
    /// it each primitive follows its normal texture's texCoord, then the clearcoat normal
    /// texture's, then TEXCOORD_0. A primitive without the set is left without TANGENT.
    #[arg(long, value_name = "N")]
    uv_set: Option<u32>,
    /// How the written TANGENTs are stored. The integer formats are KHR_mesh_quantization's
    /// (added to the file's required extensions): snorm16 is within 0.002 degrees of the
    /// float tangent, snorm8 within 0.4 degrees; w is always exact.
    #[arg(long, value_enum, default_value_t = TangentFormat::Float)]
    tangent_format: TangentFormat,
    #[command(flatten)]
    limits: LimitArgs,
}

impl RunArgs {
    /// Loads `input` and decides which primitives get tangents (`--overwrite`,
    /// `--only-normal-mapped`, `--uv-set`); the primitives left out are named in the scene's
    /// warnings.
    fn load_scene(&self, input: &Path) -> anyhow::Result<Scene> {
        let mut scene = tbn::io::load(input, &self.limits.limits())?;
        let left_out = scene.apply_tangent_policy(&tbn::io::TangentPolicy {
            overwrite: self.overwrite,
            only_normal_mapped: self.only_normal_mapped,
            uv_set: self.uv_set,
        })?;
        scene.warnings.extend(left_out);
        Ok(scene)
    }
}

#[derive(clap::Args)]
struct LimitArgs {
    /// Largest input file (and each buffer or MTL file it names), in bytes.
    #[arg(long, default_value_t = Limits::default().max_file_bytes)]
    max_file_bytes: u64,
    /// Largest vertex or index count of one primitive.
    #[arg(long, default_value_t = Limits::default().max_elements)]
    max_elements: usize,
    /// Largest glTF JSON document, in bytes.
    #[arg(long, default_value_t = Limits::default().max_json_bytes)]
    max_json_bytes: u64,
}

impl LimitArgs {
    fn limits(&self) -> Limits {
        Limits {
            max_file_bytes: self.max_file_bytes,
            max_elements: self.max_elements,
            max_json_bytes: self.max_json_bytes,
        }
    }
}

#[derive(Clone, Copy, ValueEnum)]
enum Algorithm {
    /// MikkTSpace's rules: what Blender, Substance, xNormal, Marmoset and Unity bake with.
    Mikktspace,
    /// Lengyel's method: summed face tangents, split at mirror seams.
    Lengyel,
}

impl From<Algorithm> for tbn::Algorithm {
    fn from(a: Algorithm) -> Self {
        match a {
            Algorithm::Mikktspace => tbn::Algorithm::Mikktspace,
            Algorithm::Lengyel => tbn::Algorithm::Lengyel,
        }
    }
}

#[derive(Clone, Copy, ValueEnum)]
enum TangentFormat {
    /// 32-bit floats (16 bytes per vertex).
    Float,
    /// Normalized 16-bit integers (8 bytes; adds KHR_mesh_quantization).
    Snorm16,
    /// Normalized 8-bit integers (4 bytes; adds KHR_mesh_quantization).
    Snorm8,
}

impl From<TangentFormat> for tbn::packing::TangentFormat {
    fn from(f: TangentFormat) -> Self {
        match f {
            TangentFormat::Float => tbn::packing::TangentFormat::Float,
            TangentFormat::Snorm16 => tbn::packing::TangentFormat::Snorm16,
            TangentFormat::Snorm8 => tbn::packing::TangentFormat::Snorm8,
        }
    }
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Backend {
    /// A hardware GPU if there is one (or the --device named), else the CPU.
    Auto,
    /// Vulkan compute.
    Gpu,
    /// The CPU reference implementation (multi-threaded).
    Cpu,
}

fn main() -> ExitCode {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    one_malloc_heap_under_an_address_space_limit();
    tbn::io::install_panic_hook();
    let cli = Cli::parse();
    let result = start_worker_threads()
        .and_then(|()| match tbn::io::remove_temporary_files_on_signals() {
            Err(error @ Error::OutOfMemory(_)) => Err(error.into()),
            Err(error) => {
                eprintln!("tbn: warning: {error}");
                Ok(())
            }
            Ok(()) => Ok(()),
        })
        .and_then(|()| match &cli.command {
            Some(Command::Info {
                input,
                json,
                limits,
            }) => info(input, *json, &limits.limits()),
            Some(Command::Devices) => devices(),
            Some(Command::Preview {
                input,
                output,
                size,
                yaw,
                pitch,
                algorithm,
                device,
                target,
                weight,
                limits,
            }) => preview(
                input,
                output,
                &Camera {
                    size: *size,
                    yaw: *yaw,
                    pitch: *pitch,
                },
                (*algorithm).into(),
                device,
                target.map(|t| (t, *weight)),
                &limits.limits(),
            ),
            Some(Command::Compare {
                a,
                b,
                max_angle,
                min_w_agreement,
                any_positions,
                json,
                limits,
            }) => compare(
                a,
                b,
                &CompareLimits {
                    max_angle: *max_angle,
                    min_w_agreement: *min_w_agreement,
                    check_positions: !*any_positions,
                },
                *json,
                &limits.limits(),
            ),
            Some(Command::Generate {
                kind,
                output,
                triangles,
            }) => generate(*kind, output, *triangles),
            None => run(&cli.run),
        });
    match result {
        Ok(code) => code,
        Err(error) => {
            if is_broken_pipe(&error) {
                return ExitCode::SUCCESS;
            }
            let code = match error.downcast_ref::<Error>() {
                Some(Error::Mismatch(_)) => 1,
                _ => 2,
            };
            eprintln!("tbn: {}", tbn::io::printable(&one_line(&error), 2000));
            ExitCode::from(code)
        }
    }
}

/// Under an address-space limit (`ulimit -v`) glibc's per-thread malloc heaps (64 MiB of address
/// space each, reserved when a thread first allocates, or not, depending on what is left at that
/// moment) make the memory checks guesses: the same run finished, was refused or aborted from
/// one try to the next. With one heap for all threads (`MALLOC_ARENA_MAX=1`, which glibc reads
/// only as a process starts) the checks see the address space as it is, so tbn runs itself again
/// with it, once. If that cannot be done the run goes on as it is.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
fn one_malloc_heap_under_an_address_space_limit() {
    use std::os::unix::process::CommandExt;
    if tbn::memory::address_space_limit().is_none()
        || std::env::var_os("MALLOC_ARENA_MAX").is_some()
    {
        return;
    }
    let Ok(executable) = std::env::current_exe() else {
        return;
    };
    let mut arguments = std::env::args_os();
    let mut command = std::process::Command::new(executable);
    if let Some(name) = arguments.next() {
        command.arg0(name);
    }
    // `exec` returns only when it failed.
    let _ = command.args(arguments).env("MALLOC_ARENA_MAX", "1").exec();
}

/// Starts the worker threads, as many as the cores (or `RAYON_NUM_THREADS`) and an
/// address-space limit allow ([`tbn::memory::worker_threads`]); one that cannot start is an
/// out-of-memory error, not a panic inside the first parallel step.
fn start_worker_threads() -> anyhow::Result<()> {
    let threads = tbn::memory::worker_threads();
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build_global()
        .map_err(|error| {
            Error::OutOfMemory(format!("cannot start {threads} worker threads: {error}")).into()
        })
}

/// The error and its causes on one line.
fn one_line(error: &anyhow::Error) -> String {
    let mut text = error.to_string();
    for cause in error.chain().skip(1) {
        let cause = cause.to_string();
        if !text.contains(&cause) {
            text.push_str(": ");
            text.push_str(&cause);
        }
    }
    text.push_str(advice(error));
    text.replace(['\n', '\r'], " ")
}

/// What the command line can do about a library error (the library's messages give none).
fn advice(error: &anyhow::Error) -> &'static str {
    let library = error
        .chain()
        .find_map(|cause| cause.downcast_ref::<Error>());
    match library {
        Some(Error::InvalidMesh {
            problem: tbn::error::MeshProblem::TooLarge { .. },
            ..
        }) => " (raise it with --max-elements)",
        Some(Error::Unsupported(message)) if message.contains("maxStorageBufferRange") => {
            "; use --backend cpu"
        }
        _ => "",
    }
}

/// Standard output, whose write errors name it ("standard output: No space left on device").
fn stdout() -> impl Write {
    struct Named(std::io::StdoutLock<'static>);
    impl Write for Named {
        fn write(&mut self, bytes: &[u8]) -> std::io::Result<usize> {
            self.0.write(bytes).map_err(name_stdout)
        }
        fn flush(&mut self) -> std::io::Result<()> {
            self.0.flush().map_err(name_stdout)
        }
    }
    fn name_stdout(error: std::io::Error) -> std::io::Error {
        std::io::Error::new(error.kind(), format!("standard output: {error}"))
    }
    Named(std::io::stdout().lock())
}

fn is_broken_pipe(error: &anyhow::Error) -> bool {
    error.chain().any(|cause| {
        cause
            .downcast_ref::<std::io::Error>()
            .is_some_and(|e| e.kind() == std::io::ErrorKind::BrokenPipe)
    })
}

/// Refuses an output that is not `.glb` or `.gltf`, or that is the input file itself (the
/// files the input names are checked once it is loaded, and again as it is written).
fn check_output_name(input: &Path, output: &Path) -> anyhow::Result<()> {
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
    let input_file: Vec<_> = tbn::io::FileId::of(input).into_iter().collect();
    tbn::io::check_output(output, &input_file)?;
    Ok(())
}

fn run(args: &RunArgs) -> anyhow::Result<ExitCode> {
    if let Some(out_dir) = &args.out_dir {
        return batch::run(args, out_dir);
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
    let loaded = Instant::now();
    let algorithm = tbn::Algorithm::from(args.algorithm);
    let triangles: usize = scene
        .primitives
        .iter()
        .map(|p| p.mesh.triangle_count())
        .sum();
    let spinner = batch::spinner_for(triangles, &scene.path);
    let computed_scene = compute_scene(&scene, algorithm, backend, &args.device)?;
    spinner.set_message(format!("{}: writing", scene.path.display()));
    let computed = Instant::now();
    let verification = match (args.verify, computed_scene.backend) {
        (false, _) => None,
        (true, "gpu") => Some(verify(&scene, algorithm, &computed_scene.results)?),
        (true, _) => bail!(Error::Usage(format!(
            "--verify needs the GPU backend ({})",
            computed_scene.notes.join("; ")
        ))),
    };
    let verified = Instant::now();
    let results = &computed_scene.results;
    let mut warnings = scene.warnings.clone();
    warnings.extend(computed_scene.notes.iter().cloned());
    let input = scene.path.display().to_string();
    let generated_normals = scene
        .primitives
        .iter()
        .filter(|p| p.normals_generated)
        .count();
    warnings.extend(tbn::io::write_gltf_consuming(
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
    let report = json!({
        "input": input,
        "output": output.display().to_string(),
        "algorithm": algorithm.name(),
        "backend": computed_scene.backend,
        "device": computed_scene.device,
        "primitives": results.len(),
        "triangles": total.triangles,
        "vertices_in": total.vertices_in,
        "vertices_out": total.vertices_out,
        "split_vertices": total.split_vertices,
        "degenerate_faces": total.degenerate_faces,
        "mirrored_faces": total.mirrored_faces,
        "fallback_vertices": total.fallback_vertices,
        "generated_normals": generated_normals,
        "timings_ms": {
            "load": ms(started, loaded),
            "compute": ms(loaded, computed),
            "verify": ms(computed, verified),
            "write": ms(verified, written),
            "gpu": computed_scene.gpu_timings.map(|t| json!({
                "upload": t.upload,
                "adjacency_pass": t.adjacency_pass,
                "face_pass": t.face_pass,
                "assemble_pass": t.assemble_pass,
                "resolve_pass": t.resolve_pass,
                "vertex_pass": t.vertex_pass,
                "download": t.download,
                "total": t.total,
                "dispatches": t.dispatches,
                "windows": t.windows,
            })),
            "total": ms(started, written),
        },
        "verify": verification,
        "warnings": warnings,
    });
    let mut stdout = stdout();
    if args.json {
        writeln!(stdout, "{}", serde_json::to_string_pretty(&report)?)?;
    } else {
        // --quiet silences information, not warnings.
        for warning in &warnings {
            eprintln!("tbn: warning: {}", tbn::io::printable(warning, 2000));
        }
    }
    if !args.json && !args.quiet {
        writeln!(
            stdout,
            "{} -> {}: {} primitive(s), {} triangles, {} -> {} vertices ({} split at mirror seams), \
             {} degenerate faces, {} fallback tangents; {} on {} ({}) in {:.1} ms (total {:.1} ms){}",
            report["input"].as_str().unwrap_or_default(),
            report["output"].as_str().unwrap_or_default(),
            results.len(),
            report["triangles"],
            report["vertices_in"],
            report["vertices_out"],
            report["split_vertices"],
            report["degenerate_faces"],
            report["fallback_vertices"],
            algorithm.name(),
            computed_scene.backend,
            computed_scene.device,
            report["timings_ms"]["compute"].as_f64().unwrap_or(0.0),
            report["timings_ms"]["total"].as_f64().unwrap_or(0.0),
            match &verification {
                Some(v) => format!(
                    "; verified against the CPU: max angle {:.2e} degrees, {} w mismatches, {}/{} vertices bit-identical",
                    v["max_angle_degrees"].as_f64().unwrap_or(0.0),
                    v["w_mismatches"],
                    v["bit_identical_vertices"],
                    v["vertices"]
                ),
                None => String::new(),
            }
        )?;
    }
    Ok(ExitCode::SUCCESS)
}

/// The validation mode from `TBN_VALIDATION=off|core|sync` (off by default).
fn validation_from_env() -> Validation {
    match std::env::var("TBN_VALIDATION").as_deref() {
        Ok("core") => Validation::Core,
        Ok("sync") => Validation::Synchronization,
        _ => Validation::Off,
    }
}

/// Results of one backend over a scene, with what ran them.
struct Computed {
    results: Vec<Tangents>,
    backend: &'static str,
    device: String,
    gpu_timings: Option<GpuTimings>,
    notes: Vec<String>,
}

/// The CPU backend's results for every primitive, morph targets included, and the notes the
/// targets gave.
fn cpu_results(
    scene: &Scene,
    algorithm: tbn::Algorithm,
) -> anyhow::Result<(Vec<Tangents>, Vec<String>)> {
    let mut notes = Vec::new();
    let mut results = Vec::with_capacity(scene.primitives.len());
    for p in &scene.primitives {
        if !p.compute {
            results.push(Tangents::unchanged(&p.mesh));
            continue;
        }
        let mut tangents = algorithm.compute_cpu(&p.mesh, &p.label)?;
        if !p.targets.is_empty() {
            let (targets, lines) = scene.target_tangents(p, &tangents, |mesh, label| {
                algorithm.compute_cpu(mesh, label)
            })?;
            tangents.morph_targets = targets;
            notes.extend(lines);
        }
        results.push(tangents);
    }
    Ok((results, notes))
}

/// `TBN_INJECT_FAULT=allocation|submit|wait:N:oom|lost`, a test hook that makes one Vulkan
/// call fail (see `tests/faults.rs`).
fn injected_fault() -> Option<tbn::gpu::InjectedFault> {
    use tbn::gpu::{FaultPoint, InjectedFault};
    let spec = std::env::var("TBN_INJECT_FAULT").ok()?;
    let mut parts = spec.split(':');
    let point = match parts.next()? {
        "allocation" => FaultPoint::Allocation,
        "submit" => FaultPoint::Submit,
        "wait" => FaultPoint::Wait,
        _ => return None,
    };
    let nth = parts.next()?.parse().ok()?;
    let result = match parts.next()? {
        "oom" => ash::vk::Result::ERROR_OUT_OF_DEVICE_MEMORY,
        "lost" => ash::vk::Result::ERROR_DEVICE_LOST,
        _ => return None,
    };
    Some(InjectedFault { point, nth, result })
}

/// Results of the GPU backend, with notes. With `chunks`, a primitive the device has no memory
/// for runs again in smaller chunks of whole pieces (see `tbn::gpu::chunks`).
fn gpu_results(
    gpu: &Gpu,
    scene: &Scene,
    algorithm: tbn::Algorithm,
    chunks: bool,
) -> anyhow::Result<(Vec<Tangents>, GpuTimings, Vec<String>)> {
    let overrides = LimitOverrides {
        fault: injected_fault(),
        // Test hook: `TBN_DEVICE_MEMORY=bytes` behaves like a device with that much memory.
        device_memory: std::env::var("TBN_DEVICE_MEMORY")
            .ok()
            .and_then(|v| v.parse().ok()),
        ..Default::default()
    };
    let mut notes = Vec::new();
    let mut total = GpuTimings::default();
    let mut results = Vec::new();
    let add = |a: Option<f64>, b: Option<f64>| match (a, b) {
        (None, None) => None,
        (a, b) => Some(a.unwrap_or(0.0) + b.unwrap_or(0.0)),
    };
    for primitive in &scene.primitives {
        let (mesh, label) = (&primitive.mesh, &primitive.label);
        if !primitive.compute {
            results.push(Tangents::unchanged(mesh));
            continue;
        }
        let (tangents, t) = match gpu.compute(mesh, algorithm, label, &overrides) {
            Err(e) if chunks && e.is_gpu_out_of_memory() => {
                let message = e.to_string();
                let (tangents, t, count) = gpu
                    .compute_in_chunks(mesh, algorithm, label, &overrides)
                    .map_err(|e| {
                        if e.is_gpu_out_of_memory() {
                            Error::GpuOutOfMemory(format!("{message}; {e}"))
                        } else {
                            e
                        }
                    })?;
                notes.push(format!(
                    "{message}; ran {label} in {count} smaller chunks instead"
                ));
                (tangents, t)
            }
            other => other?,
        };
        let mut tangents = tangents;
        if !primitive.targets.is_empty() {
            let (targets, lines) = scene.target_tangents(primitive, &tangents, |mesh, label| {
                gpu.compute(mesh, algorithm, label, &overrides)
                    .map(|(tangents, _)| tangents)
            })?;
            tangents.morph_targets = targets;
            notes.extend(lines);
        }
        total = GpuTimings {
            upload: total.upload + t.upload,
            adjacency_pass: add(total.adjacency_pass, t.adjacency_pass),
            face_pass: add(total.face_pass, t.face_pass),
            assemble_pass: add(total.assemble_pass, t.assemble_pass),
            resolve_pass: add(total.resolve_pass, t.resolve_pass),
            vertex_pass: add(total.vertex_pass, t.vertex_pass),
            download: total.download + t.download,
            total: total.total + t.total,
            dispatches: total.dispatches + t.dispatches,
            windows: total.windows.max(t.windows),
        };
        results.push(tangents);
    }
    fail_on_validation(gpu.take_messages())?;
    Ok((results, total, notes))
}

/// Prints the validation layers' messages (TBN_VALIDATION) and fails when there are any.
fn fail_on_validation(messages: Vec<String>) -> anyhow::Result<()> {
    for message in &messages {
        eprintln!("tbn: validation: {}", message.replace('\n', " "));
    }
    if !messages.is_empty() {
        bail!(Error::Gpu(format!(
            "{} validation message(s)",
            messages.len()
        )));
    }
    Ok(())
}

/// The scene to process and where its output goes: the input, or the demo mesh without one.
fn load_input(args: &RunArgs) -> anyhow::Result<(Scene, PathBuf)> {
    Ok(match args.paths.as_slice() {
        [input, output] => {
            check_output_name(input, output)?;
            let scene = args.load_scene(input)?;
            tbn::io::check_output(output, &scene.reads)?;
            (scene, output.clone())
        }
        [_] => bail!(Error::Usage(
            "missing OUTPUT: tbn INPUT OUTPUT.glb (see tbn --help)".into()
        )),
        [] => (
            tbn::io::scene_from_mesh("mirrored-torus", tbn::generate::mirrored_torus(96, 48)),
            PathBuf::from("tbn-demo.glb"),
        ),
        _ => bail!(Error::Usage(
            "several inputs need --out-dir: tbn A.obj B.gltf DIR --out-dir OUT".into()
        )),
    })
}

/// `--backend auto` without `--device` or `--verify` runs on the CPU when the only Vulkan
/// devices are software drivers (lavapipe): they run the same math on the same cores, slower.
fn effective_backend(args: &RunArgs) -> Backend {
    let software_only =
        || tbn::gpu::list_devices().map_or(true, |devices| devices.iter().all(|d| d.kind == "CPU"));
    if args.backend == Backend::Auto && args.device.is_none() && !args.verify && software_only() {
        Backend::Cpu
    } else {
        args.backend
    }
}

fn open_gpu(device: &Option<String>, algorithm: tbn::Algorithm) -> tbn::Result<Gpu> {
    Gpu::for_algorithms(
        &ContextOptions {
            device: device.clone(),
            validation: validation_from_env(),
            graphics: false,
        },
        &[algorithm],
    )
}

fn compute_scene(
    scene: &Scene,
    algorithm: tbn::Algorithm,
    backend: Backend,
    device: &Option<String>,
) -> anyhow::Result<Computed> {
    if backend == Backend::Cpu {
        return cpu_computed(scene, algorithm, Vec::new());
    }
    let note = match open_gpu(device, algorithm) {
        Ok(gpu) => match try_gpu(scene, algorithm, backend, &gpu)? {
            Ok(computed) => return Ok(computed),
            // The device is closed here, so its memory is free again before the CPU starts.
            Err(note) => note,
        },
        Err(e) if backend == Backend::Auto => format!("{e}; used the CPU"),
        Err(e) => return Err(e.into()),
    };
    cpu_computed(scene, algorithm, vec![note])
}

/// [`compute_scene`] with the device already opened and kept open (or the reason there is
/// none), for batches.
fn compute_scene_on(
    scene: &Scene,
    algorithm: tbn::Algorithm,
    backend: Backend,
    gpu: Result<&Gpu, String>,
) -> anyhow::Result<Computed> {
    if backend == Backend::Cpu {
        return cpu_computed(scene, algorithm, Vec::new());
    }
    let note = match gpu {
        Ok(gpu) => match try_gpu(scene, algorithm, backend, gpu)? {
            Ok(computed) => return Ok(computed),
            Err(note) => note,
        },
        Err(e) => format!("{e}; used the CPU"),
    };
    cpu_computed(scene, algorithm, vec![note])
}

/// The CPU backend's results, with `notes` for the report.
fn cpu_computed(
    scene: &Scene,
    algorithm: tbn::Algorithm,
    mut notes: Vec<String>,
) -> anyhow::Result<Computed> {
    let (results, target_notes) = cpu_results(scene, algorithm)?;
    notes.extend(target_notes);
    Ok(Computed {
        results,
        backend: "cpu",
        device: format!("cpu ({} threads)", rayon::current_num_threads()),
        gpu_timings: None,
        notes,
    })
}

/// The GPU backend's results; `Ok(Err(note))` when `--backend auto` should use the CPU instead
/// (a device error or out-of-memory that smaller chunks did not cure).
fn try_gpu(
    scene: &Scene,
    algorithm: tbn::Algorithm,
    backend: Backend,
    gpu: &Gpu,
) -> anyhow::Result<Result<Computed, String>> {
    match gpu_results(gpu, scene, algorithm, backend == Backend::Auto) {
        Ok((results, timings, notes)) => Ok(Ok(Computed {
            results,
            backend: "gpu",
            device: gpu.info().name.clone(),
            gpu_timings: Some(timings),
            notes,
        })),
        Err(e)
            if backend == Backend::Auto
                && matches!(
                    e.downcast_ref::<Error>(),
                    Some(
                        Error::Gpu(_)
                            | Error::Vulkan { .. }
                            | Error::Unsupported(_)
                            | Error::GpuOutOfMemory(_)
                            | Error::OutOfMemory(_)
                    )
                ) =>
        {
            Ok(Err(format!("{}; used the CPU", one_line(&e))))
        }
        Err(e) => Err(e),
    }
}

/// The documented `--verify` tolerance: largest tangent angle between the backends.
const VERIFY_MAX_DEGREES: f64 = 0.001;

/// Compares GPU results with the CPU reference; `Err(Mismatch)` beyond the tolerance.
fn verify(
    scene: &Scene,
    algorithm: tbn::Algorithm,
    gpu: &[Tangents],
) -> anyhow::Result<serde_json::Value> {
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
    let report = json!({
        "max_angle_degrees": max_angle,
        "max_length_error": max_length_error,
        "w_mismatches": w_mismatches,
        "primitives_with_different_splits": split_mismatches,
        "bit_identical_vertices": identical,
        "vertices": total,
        "tolerance_degrees": VERIFY_MAX_DEGREES,
    });
    if max_angle > VERIFY_MAX_DEGREES || w_mismatches > 0 || split_mismatches > 0 {
        eprintln!("tbn: verify: {report}");
        bail!(Error::Mismatch(format!(
            "GPU and CPU differ: max angle {max_angle:.6} degrees, {w_mismatches} w mismatches, {split_mismatches} primitives split differently"
        )));
    }
    Ok(report)
}

/// The most triangles `tbn generate` makes (about 10 GB of mesh and file).
const MOST_GENERATED_TRIANGLES: u64 = 100_000_000;

fn generate(kind: MeshKind, output: &Path, triangles: u64) -> anyhow::Result<ExitCode> {
    use tbn::generate as g;
    if triangles > MOST_GENERATED_TRIANGLES {
        bail!(Error::Usage(format!(
            "generate --triangles {triangles}: at most {MOST_GENERATED_TRIANGLES}"
        )));
    }
    if !output
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("glb") || e.eq_ignore_ascii_case("gltf"))
    {
        bail!(Error::Usage(format!(
            "{}: the output must end in .glb or .gltf",
            output.display()
        )));
    }
    tbn::io::check_output(output, &[])?;
    // The mesh (about 40 bytes a triangle with its normals) and the file being assembled.
    tbn::memory::ensure_memory(
        (triangles as usize).saturating_mul(100),
        &format!("generate: {triangles} triangles"),
    )?;
    let side = |per_cell: f64| ((triangles as f64 / per_cell).sqrt().round() as u32).max(1);
    let (name, mesh) = match kind {
        MeshKind::Torus => ("torus", g::torus_with_triangles(triangles)),
        MeshKind::Sphere => ("sphere", g::uv_sphere(side(1.0), side(4.0))),
        MeshKind::NoisyGrid => ("noisy-grid", g::grid(side(2.0), 4.0, false)),
        MeshKind::MirroredGrid => ("mirrored-grid", g::grid(side(2.0), 1.0, true)),
    };
    let count = mesh.triangle_count();
    let scene = tbn::io::scene_from_mesh(name, mesh.with_smooth_normals());
    tbn::io::write_gltf_without_tangents(&scene, output)?;
    println!("{}: {name}, {count} triangles", output.display());
    Ok(ExitCode::SUCCESS)
}

/// One primitive's label, corner positions and corner tangents (index order).
/// A primitive's label, corner positions and corner tangents (`None` without a float `VEC4`
/// `TANGENT`).
type Corners = (String, Vec<[f32; 3]>, Option<Vec<[f32; 4]>>);

/// Per-corner positions and tangents of every triangle primitive of a glTF file, in index order.
fn corner_tangents(scene: &Scene) -> Vec<Corners> {
    scene
        .primitives
        .iter()
        .map(|p| {
            let positions = p.mesh.indices.iter().map(|&i| p.mesh.positions[i as usize]);
            let tangents = p.tangents.as_ref().map(|tangents| {
                p.mesh
                    .indices
                    .iter()
                    .map(|&i| tangents[i as usize])
                    .collect()
            });
            (p.label.clone(), positions.collect(), tangents)
        })
        .collect()
}

/// What `tbn compare` holds two files to.
#[derive(Clone, Copy)]
struct CompareLimits {
    /// Largest angle (degrees) between corresponding tangents.
    max_angle: f64,
    /// Smallest share of corners (percent) whose w agrees.
    min_w_agreement: f64,
    /// Whether corresponding corners must be at the same position.
    check_positions: bool,
}

fn compare(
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
    let (scene_a, scene_b) = (tbn::io::load(a, limits)?, tbn::io::load(b, limits)?);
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
            let angle = tbn::tangents::angle_degrees(*ta, *tb);
            let angle = if angle.is_nan() { 180.0 } else { angle };
            for (count, limit) in within.iter_mut().zip(thresholds) {
                *count += usize::from(angle <= limit);
            }
            w_agree += usize::from(ta[3].signum() == tb[3].signum());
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
        "not_compared": not_compared,
    });
    let mut stdout = stdout();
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

fn parse_size(text: &str) -> Result<(u32, u32), String> {
    let (w, h) = text
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("'{text}' is not WIDTHxHEIGHT"))?;
    let parse = |s: &str| match s.trim().parse::<u32>() {
        Ok(v) if (16..=8192).contains(&v) => Ok(v),
        _ => Err(format!("'{s}' is not a size from 16 to 8192")),
    };
    Ok((parse(w)?, parse(h)?))
}

/// The largest normal map `preview` decodes (16384 x 16384, the usual Vulkan image limit).
const MOST_NORMAL_MAP_PIXELS: u64 = 16384 * 16384;

/// Decodes a PNG or JPEG normal map to RGBA8 (other formats: `None`, and the procedural pattern).
fn decode_normal_map(bytes: &[u8]) -> Option<tbn::gpu::preview::Image> {
    if bytes.starts_with(&[0xFF, 0xD8]) {
        return decode_jpeg(bytes);
    }
    let mut decoder = png::Decoder::new(std::io::Cursor::new(bytes));
    decoder.set_transformations(png::Transformations::normalize_to_color8());
    let mut reader = decoder.read_info().ok()?;
    // The header's size is the file's word: a 200-byte PNG may declare 100000 x 100000 pixels.
    let (width, height) = (reader.info().width as u64, reader.info().height as u64);
    if width * height > MOST_NORMAL_MAP_PIXELS {
        eprintln!(
            "tbn: warning: the normal map is {width}x{height}, over {MOST_NORMAL_MAP_PIXELS} pixels; not used"
        );
        return None;
    }
    let size = reader.output_buffer_size()?;
    if let Err(error) = tbn::memory::ensure_memory(size.saturating_mul(2), "the normal map") {
        eprintln!("tbn: warning: {error}; not used");
        return None;
    }
    let mut buffer = vec![0; size];
    let info = reader.next_frame(&mut buffer).ok()?;
    let pixels = &buffer[..info.buffer_size()];
    let rgba = match info.color_type {
        png::ColorType::Rgba => pixels.to_vec(),
        png::ColorType::Rgb => pixels
            .chunks_exact(3)
            .flat_map(|p| [p[0], p[1], p[2], 255])
            .collect(),
        _ => return None,
    };
    Some(tbn::gpu::preview::Image {
        width: info.width,
        height: info.height,
        rgba,
    })
}

/// Decodes a JPEG normal map to RGBA8 (zune-jpeg), within the same size and memory checks.
fn decode_jpeg(bytes: &[u8]) -> Option<tbn::gpu::preview::Image> {
    use zune_jpeg::zune_core::colorspace::ColorSpace;
    use zune_jpeg::zune_core::options::DecoderOptions;
    let side = 16384;
    let options = DecoderOptions::default()
        .jpeg_set_out_colorspace(ColorSpace::RGBA)
        .set_max_width(side)
        .set_max_height(side);
    let mut decoder =
        zune_jpeg::JpegDecoder::new_with_options(std::io::Cursor::new(bytes), options);
    if let Err(error) = decoder.decode_headers() {
        eprintln!("tbn: warning: the JPEG normal map cannot be read ({error}); not used");
        return None;
    }
    let info = decoder.info()?;
    let size = decoder.output_buffer_size()?;
    if let Err(error) = tbn::memory::ensure_memory(size.saturating_mul(2), "the normal map") {
        eprintln!("tbn: warning: {error}; not used");
        return None;
    }
    let rgba = decoder
        .decode()
        .map_err(|error| {
            eprintln!("tbn: warning: the JPEG normal map cannot be decoded ({error}); not used")
        })
        .ok()?;
    Some(tbn::gpu::preview::Image {
        width: info.width as u32,
        height: info.height as u32,
        rgba,
    })
}

/// Encodes RGBA8 pixels as PNG.
fn encode_png(image: &tbn::gpu::preview::Image) -> anyhow::Result<Vec<u8>> {
    let mut bytes = Vec::new();
    let mut encoder = png::Encoder::new(&mut bytes, image.width, image.height);
    encoder.set_color(png::ColorType::Rgba);
    encoder.set_depth(png::BitDepth::Eight);
    let mut writer = encoder.write_header()?;
    writer.write_image_data(&image.rgba)?;
    writer.finish()?;
    Ok(bytes)
}

/// How `tbn preview` looks at the mesh.
#[derive(Clone, Copy)]
struct Camera {
    /// Image width and height.
    size: (u32, u32),
    /// Degrees around the vertical axis.
    yaw: f32,
    /// Degrees above the horizon.
    pitch: f32,
}

/// `target`: a morph target and its weight to show applied.
fn preview(
    input: &Path,
    output: &Path,
    camera: &Camera,
    algorithm: tbn::Algorithm,
    device: &Option<String>,
    target: Option<(usize, f32)>,
    limits: &Limits,
) -> anyhow::Result<ExitCode> {
    let Camera {
        size: (width, height),
        yaw,
        pitch,
    } = *camera;
    if !output
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("png"))
    {
        bail!(Error::Usage(format!(
            "{}: the preview must end in .png",
            output.display()
        )));
    }
    let scene = tbn::io::load(input, limits)?;
    tbn::io::check_output(output, &scene.reads)?;
    let (results, _) = cpu_results(&scene, algorithm)?;
    let mut vertices = Vec::new();
    let mut indices = Vec::new();
    let mut morphed_primitives = 0;
    for (primitive, result) in scene.primitives.iter().zip(&results) {
        let base = vertices.len() as u32;
        let blended = match target {
            Some((k, weight)) if k < primitive.targets.len() => {
                let (positions, normals) = scene.target_displacements(primitive, k)?;
                let zeros = vec![[0.0; 3]; primitive.mesh.vertex_count()];
                let none = vec![[0.0; 3]; result.tangents.len()];
                let tangents = result
                    .morph_targets
                    .get(k)
                    .and_then(Option::as_ref)
                    .unwrap_or(&none);
                morphed_primitives += 1;
                Some(tbn::morph::blended(
                    &primitive.mesh,
                    result,
                    positions.as_deref().unwrap_or(&zeros),
                    normals.as_deref(),
                    tangents,
                    weight,
                ))
            }
            _ => None,
        };
        let (mesh, result) = match &blended {
            Some((mesh, tangents)) => (mesh, tangents),
            None => (&primitive.mesh, result),
        };
        vertices.extend(tbn::gpu::preview::vertices(mesh, result));
        indices.extend(result.indices.iter().map(|&i| base + i));
    }
    if let Some((k, _)) = target.filter(|_| morphed_primitives == 0) {
        bail!(Error::Usage(format!(
            "{}: no primitive has morph target {k}",
            input.display()
        )));
    }
    let normal_map = match scene.primitives.as_slice() {
        [only] => tbn::io::normal_texture_bytes(&scene, only).and_then(|b| decode_normal_map(&b)),
        _ => None,
    };
    let context = tbn::gpu::Context::new(&ContextOptions {
        device: device.clone(),
        validation: validation_from_env(),
        graphics: true,
    })?;
    let image = tbn::gpu::preview::render(
        &context,
        &tbn::gpu::preview::PreviewRequest {
            vertices: &vertices,
            indices: &indices,
            normal_map: normal_map.as_ref(),
            width,
            height,
            yaw_degrees: yaw,
            pitch_degrees: pitch,
        },
    )?;
    fail_on_validation(context.take_messages())?;
    tbn::io::write_file(output, &encode_png(&image)?, &scene.reads)?;
    println!(
        "{} -> {}: {}x{} preview of {} triangles ({} tangents, rendered on {}), normal map: {}",
        input.display(),
        output.display(),
        image.width,
        image.height,
        indices.len() / 3,
        algorithm.name(),
        context.info().name,
        if normal_map.is_some() {
            "the file's"
        } else {
            "procedural"
        }
    );
    Ok(ExitCode::SUCCESS)
}

fn devices() -> anyhow::Result<ExitCode> {
    let devices = tbn::gpu::list_devices()?;
    let mut stdout = stdout();
    if devices.is_empty() {
        writeln!(stdout, "no Vulkan devices")?;
    }
    for d in devices {
        writeln!(
            stdout,
            "{}: {} ({}), driver {}, Vulkan {}\n   maxStorageBufferRange {}, maxComputeWorkGroupCount {:?}, \
             maxMemoryAllocationSize {}, minStorageBufferOffsetAlignment {}, timestampPeriod {} ns",
            d.index,
            d.name,
            d.kind,
            d.driver,
            d.api_version,
            d.max_storage_buffer_range,
            d.max_compute_work_group_count,
            d.max_memory_allocation_size,
            d.min_storage_buffer_offset_alignment,
            d.timestamp_period
        )?;
    }
    Ok(ExitCode::SUCCESS)
}

fn info(input: &Path, as_json: bool, limits: &Limits) -> anyhow::Result<ExitCode> {
    let scene = tbn::io::load(input, limits)?;
    let mut rows = Vec::new();
    for primitive in &scene.primitives {
        let tangents = tbn::mikktspace::compute(&primitive.mesh, &primitive.label)?;
        let stats = tangents.stats;
        let (zero_area, zero_uv_area) = degenerate_kinds(&primitive.mesh);
        rows.push(json!({
            "primitive": primitive.label,
            "triangles": stats.triangles,
            "vertices": stats.vertices_in,
            "uv_seam_positions": uv_seam_positions(&primitive.mesh),
            "mirrored_faces": stats.mirrored_faces,
            "mirror_seam_vertices": stats.split_vertices,
            "degenerate_faces": stats.degenerate_faces,
            "fallback_vertices": stats.fallback_vertices,
            "zero_area_faces": zero_area,
            "zero_uv_area_faces": zero_uv_area,
            "missing_normals": primitive.normals_generated,
            "texture_coordinates": primitive.uv_source,
            "attributes": primitive
                .attributes
                .iter()
                .map(|a| a.semantic.clone())
                .chain(primitive.has_tangents.then(|| "TANGENT".to_string()))
                .collect::<Vec<_>>(),
            "morph_targets": primitive.targets.len(),
        }));
    }
    let mut stdout = stdout();
    if as_json {
        let report = json!({ "input": input.display().to_string(), "primitives": rows, "warnings": scene.warnings });
        writeln!(stdout, "{}", serde_json::to_string_pretty(&report)?)?;
        return Ok(ExitCode::SUCCESS);
    }
    writeln!(
        stdout,
        "{}: {} triangle primitive(s)",
        input.display(),
        rows.len()
    )?;
    for row in &rows {
        writeln!(
            stdout,
            "  {}\n    {} triangles, {} vertices, attributes {}\n    UV seams at {} positions, {} mirrored faces, \
             {} mirror-seam vertices, {} degenerate faces ({} of zero area, {} of zero UV area), {} fallback tangents, normals {}",
            row["primitive"].as_str().unwrap_or_default(),
            row["triangles"],
            row["vertices"],
            row["attributes"].as_array().map(|a| a.iter().filter_map(|s| s.as_str()).collect::<Vec<_>>().join(" ")).unwrap_or_default(),
            row["uv_seam_positions"],
            row["mirrored_faces"],
            row["mirror_seam_vertices"],
            row["degenerate_faces"],
            row["zero_area_faces"],
            row["zero_uv_area_faces"],
            row["fallback_vertices"],
            if row["missing_normals"].as_bool() == Some(true) { "missing (computed)" } else { "present" },
        )?;
    }
    for warning in &scene.warnings {
        writeln!(stdout, "  warning: {warning}")?;
    }
    Ok(ExitCode::SUCCESS)
}

/// Faces of zero area (in positions) and faces of zero UV area but not of zero area: the two
/// kinds of faces without a tangent of their own.
fn degenerate_kinds(mesh: &tbn::Mesh) -> (usize, usize) {
    let (mut zero_area, mut zero_uv_area) = (0, 0);
    for face in mesh.indices.chunks_exact(3) {
        let p = [0, 1, 2].map(|k| glam::Vec3::from(mesh.positions[face[k] as usize]));
        let t = [0, 1, 2].map(|k| glam::Vec2::from(mesh.uvs[face[k] as usize]));
        if (p[1] - p[0]).cross(p[2] - p[0]) == glam::Vec3::ZERO {
            zero_area += 1;
        } else if (t[1] - t[0]).perp_dot(t[2] - t[0]) == 0.0 {
            zero_uv_area += 1;
        }
    }
    (zero_area, zero_uv_area)
}

/// Positions shared by vertices with different UVs: the UV seams of the mesh.
fn uv_seam_positions(mesh: &tbn::Mesh) -> usize {
    let mut by_position: std::collections::HashMap<[u32; 3], Vec<[u32; 2]>> = Default::default();
    for (p, uv) in mesh.positions.iter().zip(&mesh.uvs) {
        let uvs = by_position.entry(p.map(f32::to_bits)).or_default();
        let uv = uv.map(f32::to_bits);
        if !uvs.contains(&uv) {
            uvs.push(uv);
        }
    }
    by_position.values().filter(|uvs| uvs.len() > 1).count()
}
