//! Which backend runs a scene (the CPU reference or Vulkan compute), falling back to the CPU
//! where `--backend auto` allows, with the notes the report carries.

use crate::args::{Backend, RunArgs};
use crate::output::one_line;
use anyhow::bail;
use tbn::gpu::{ContextOptions, DeviceKind, Gpu, GpuTimings, PipelineOptions, Validation};
use tbn::{Error, Tangents};
use tbn_formats::Scene;

/// Results of one backend over a scene, with what ran them.
pub(crate) struct Computed {
    pub(crate) results: Vec<Tangents>,
    pub(crate) backend: Ran,
    pub(crate) device: String,
    /// The device is Vulkan on the CPU (lavapipe, SwiftShader), whose divisions and square
    /// roots are IEEE's, as the CPU reference's are.
    pub(crate) software_device: bool,
    pub(crate) gpu_timings: Option<GpuTimings>,
    pub(crate) notes: Vec<String>,
}

/// The backend that ran: what `--backend auto` turned out to be.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Ran {
    /// The CPU reference.
    Cpu,
    /// Vulkan compute.
    Gpu,
}

impl std::fmt::Display for Ran {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Ran::Cpu => "cpu",
            Ran::Gpu => "gpu",
        })
    }
}

/// The CPU backend's results for every primitive, morph targets included, and the notes the
/// targets gave.
pub(crate) fn cpu_results(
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
                algorithm
                    .compute_cpu(mesh, label)
                    .map_err(anyhow::Error::from)
            })?;
            tangents.morph_targets = targets;
            notes.extend(lines);
        }
        results.push(tangents);
    }
    Ok((results, notes))
}

/// The GPU entry points, with the environment's test hooks when the binary was built with the
/// `testing` feature: `TBN_INJECT_FAULT=allocation|submit|wait:N:oom|lost` makes one Vulkan call
/// fail, `TBN_DEVICE_MEMORY=bytes` behaves like a device with that much memory (see
/// `tests/faults.rs`). The binary users build reads neither.
struct Device<'a> {
    gpu: &'a Gpu,
    #[cfg(feature = "testing")]
    overrides: tbn::gpu::LimitOverrides,
}

impl<'a> Device<'a> {
    fn new(gpu: &'a Gpu) -> Self {
        Device {
            gpu,
            #[cfg(feature = "testing")]
            overrides: tbn::gpu::LimitOverrides {
                fault: injected_fault(),
                device_memory: std::env::var("TBN_DEVICE_MEMORY")
                    .ok()
                    .and_then(|v| v.parse().ok()),
                ..Default::default()
            },
        }
    }

    fn compute(
        &self,
        mesh: &tbn::Mesh,
        algorithm: tbn::Algorithm,
        label: &str,
    ) -> tbn::Result<(Tangents, GpuTimings)> {
        #[cfg(feature = "testing")]
        return self
            .gpu
            .compute_with(mesh, algorithm, label, &self.overrides);
        #[cfg(not(feature = "testing"))]
        self.gpu.compute(mesh, algorithm, label)
    }

    fn compute_in_chunks(
        &self,
        mesh: &tbn::Mesh,
        algorithm: tbn::Algorithm,
        label: &str,
    ) -> tbn::Result<(Tangents, GpuTimings, usize)> {
        #[cfg(feature = "testing")]
        return self
            .gpu
            .compute_in_chunks_with(mesh, algorithm, label, &self.overrides);
        #[cfg(not(feature = "testing"))]
        self.gpu.compute_in_chunks(mesh, algorithm, label)
    }
}

#[cfg(feature = "testing")]
/// `TBN_INJECT_FAULT`, parsed.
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
    let device = Device::new(gpu);
    let mut notes = Vec::new();
    let mut total = GpuTimings::default();
    let mut results = Vec::new();
    for primitive in &scene.primitives {
        let (mesh, label) = (&primitive.mesh, &primitive.label);
        if !primitive.compute {
            results.push(Tangents::unchanged(mesh));
            continue;
        }
        let (tangents, t) = match device.compute(mesh, algorithm, label) {
            Err(e) if chunks && e.is_gpu_out_of_memory() => {
                let message = e.to_string();
                let (tangents, t, count) = device
                    .compute_in_chunks(mesh, algorithm, label)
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
                device
                    .compute(mesh, algorithm, label)
                    .map(|(tangents, _)| tangents)
                    .map_err(anyhow::Error::from)
            })?;
            tangents.morph_targets = targets;
            notes.extend(lines);
        }
        total.add(&t);
        results.push(tangents);
    }
    fail_on_validation(gpu.take_messages())?;
    Ok((results, total, notes))
}

/// `--backend auto` without `--device` or `--verify` runs on the CPU when the only Vulkan
/// devices are software drivers (lavapipe): they run the same math on the same cores, slower.
/// Where the kernel offers no GPU at all ([`no_gpu_device_node`]) the Vulkan loader is not
/// asked.
pub(crate) fn effective_backend(args: &RunArgs) -> Backend {
    let software_only = || {
        no_gpu_device_node()
            || tbn::gpu::list_devices().map_or(true, |devices| {
                devices.iter().all(|d| d.kind == tbn::gpu::DeviceKind::Cpu)
            })
    };
    if args.backend == Backend::Auto && args.device.is_none() && !args.verify && software_only() {
        Backend::Cpu
    } else {
        args.backend
    }
}

/// Whether this Linux machine has no device node a hardware Vulkan driver could use: every
/// one works through a DRM render node (`/dev/dri/renderD*`: Mesa's drivers, AMDVLK), NVIDIA's
/// (`/dev/nvidia*`) or WSL's (`/dev/dxg`). With none, the loader could list only software
/// devices, and asking it loads every installed driver first (Mesa's three and LLVM on this
/// project's machines: about a quarter more CPU time for a 1M-triangle run). Elsewhere, and when
/// `/dev` cannot be read, the loader is asked.
fn no_gpu_device_node() -> bool {
    if !cfg!(target_os = "linux") {
        return false;
    }
    let names = |dir: &str| -> std::io::Result<Vec<String>> {
        Ok(std::fs::read_dir(dir)?
            .flatten()
            .map(|entry| entry.file_name().to_string_lossy().into_owned())
            .collect())
    };
    let Ok(devices) = names("/dev") else {
        return false;
    };
    // No /dev/dri: no DRM device at all.
    let render_nodes = names("/dev/dri").unwrap_or_default();
    !(render_nodes.iter().any(|n| n.starts_with("renderD"))
        || devices
            .iter()
            .any(|n| n.starts_with("nvidia") || n == "dxg"))
}

/// Opens the device for `algorithm`, its shaders' divisions and square roots moved by
/// `simulated_gpu_ulps` ULP ([`simulated_gpu_ulps`]).
pub(crate) fn open_gpu(
    device: &Option<String>,
    algorithm: tbn::Algorithm,
    simulated_gpu_ulps: u32,
) -> tbn::Result<Gpu> {
    Gpu::with_pipeline_options(
        &ContextOptions {
            device: device.clone(),
            validation: validation_from_env(),
            graphics: false,
        },
        &PipelineOptions {
            algorithms: &[algorithm],
            simulated_gpu_ulps,
            ..Default::default()
        },
    )
}

/// The most ULP `TBN_SIMULATE_GPU_ULPS` may ask for.
const MAX_SIMULATED_ULPS: u32 = 1 << 20;

/// `TBN_SIMULATE_GPU_ULPS=N` (0 when unset): every division and square root of the shaders
/// moved by a deterministic pseudo-random amount of up to N ULP, as a conformant device may
/// round them (`docs/architecture.md`, "Verifying on hardware").
pub(crate) fn simulated_gpu_ulps() -> anyhow::Result<u32> {
    let Some(value) = std::env::var_os("TBN_SIMULATE_GPU_ULPS") else {
        return Ok(0);
    };
    match value.to_str().and_then(|v| v.trim().parse::<u32>().ok()) {
        Some(n) if n <= MAX_SIMULATED_ULPS => Ok(n),
        _ => anyhow::bail!(
            "TBN_SIMULATE_GPU_ULPS must be a whole number of ULP from 0 to {MAX_SIMULATED_ULPS}, not {value:?}"
        ),
    }
}

pub(crate) fn compute_scene(
    scene: &Scene,
    algorithm: tbn::Algorithm,
    backend: Backend,
    device: &Option<String>,
) -> anyhow::Result<Computed> {
    if backend == Backend::Cpu {
        return cpu_computed(scene, algorithm, Vec::new());
    }
    let note = match open_gpu(device, algorithm, simulated_gpu_ulps()?) {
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
pub(crate) fn compute_scene_on(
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
        backend: Ran::Cpu,
        device: format!("cpu ({} threads)", rayon::current_num_threads()),
        software_device: false,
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
            backend: Ran::Gpu,
            device: gpu.info().name.clone(),
            software_device: gpu.info().kind == DeviceKind::Cpu,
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

/// The validation mode from `TBN_VALIDATION=off|core|sync` (off by default).
pub(crate) fn validation_from_env() -> Validation {
    match std::env::var("TBN_VALIDATION").as_deref() {
        Ok("core") => Validation::Core,
        Ok("sync") => Validation::Synchronization,
        _ => Validation::Off,
    }
}

/// Prints the validation layers' messages (TBN_VALIDATION) and fails when there are any.
pub(crate) fn fail_on_validation(messages: Vec<String>) -> anyhow::Result<()> {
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
