//! The Vulkan backend: the only module with `unsafe`. `context` is the standalone instance and
//! device for the CLI and tests; [`core`] is the embeddable core (both algorithms) that borrows
//! a device, with its [`Scratch`] memory and the [`InfoHeader`] it writes; `standalone` runs
//! the core on tbn's own buffers; [`preview`] renders a mesh's tangents headless.
//!
//! Inside the core: `buffers` are the engine's ranges as the core reads and writes them,
//! `bindings` lays them out over the descriptor windows (safe arithmetic, unit-tested, before
//! anything is recorded), `pipelines` builds the passes, `record` checks a recording and
//! records the passes with their barriers, `final_vertices` is the optional last pass,
//! `memory` allocates tbn's own buffers, `timings` names each algorithm's stages and `testing`
//! holds the fault and limit hooks the tests use.

mod bindings;
mod buffers;
mod chunks;
mod context;
#[cfg(test)]
mod contract;
pub mod core;
mod final_vertices;
mod info;
mod memory;
mod passes;
mod pipelines;
pub mod preview;
mod record;
mod scratch;
mod shared;
mod standalone;
mod testing;
mod timings;
mod vulkan;

pub use self::core::{PipelineOptions, Requirements, TangentPipelines, REQUIREMENTS};
pub use buffers::{
    output_sizes, BufferRange, FinalVertices, IndexType, MeshInput, MeshOutput, OutputSizes,
    VertexCopy, VertexStream, MAX_VERTEX_COPIES,
};
pub use context::{list_devices, Context, ContextOptions, DeviceInfo, DeviceKind, Validation};
pub use info::{InfoHeader, INFO_WORDS};
pub(crate) use memory::find_memory_type;
pub(crate) use passes::{Items, Pass, Recipe, Step};
pub use scratch::{Scratch, ScratchCapacity};
pub use shared::Recorded;
use testing::LimitOverrides as Overrides;
#[doc(hidden)]
#[cfg(feature = "testing")]
pub use testing::{FaultPoint, InjectedFault, LimitOverrides};
pub use timings::{stage_names, GpuTimings, StageTime};

use crate::error::Result;
use crate::mesh::Mesh;
use crate::tangents::{validate, Tangents};
use crate::Algorithm;

/// A ready-to-use GPU backend: its own context plus the compiled pipelines.
pub struct Gpu {
    // Declared first so it is dropped before the context whose device it borrows.
    pipelines: TangentPipelines,
    context: Context,
}

impl Gpu {
    /// Creates a context and the pipelines of both algorithms.
    pub fn new(options: &ContextOptions) -> Result<Self> {
        Self::for_algorithms(options, &Algorithm::ALL)
    }

    /// Creates a context and the pipelines of `algorithms` only (faster to start).
    pub fn for_algorithms(options: &ContextOptions, algorithms: &[Algorithm]) -> Result<Self> {
        Self::with_pipeline_options(
            options,
            &PipelineOptions {
                algorithms,
                ..Default::default()
            },
        )
    }

    /// Creates a context and the pipelines `pipelines` asks for. Its `pipeline_cache` is not
    /// used: a cache belongs to a device, and this one creates its own.
    pub fn with_pipeline_options(
        options: &ContextOptions,
        pipelines: &PipelineOptions,
    ) -> Result<Self> {
        let pipelines = &PipelineOptions {
            pipeline_cache: ash::vk::PipelineCache::null(),
            ..*pipelines
        };
        let context = Context::new(options)?;
        // SAFETY: the context's handles are related, and its device outlives the pipelines
        // (declared before it, so dropped first; every standalone run retires its scratch); no
        // pipeline cache.
        let pipelines = unsafe {
            TangentPipelines::new(
                context.instance(),
                context.physical_device(),
                context.device(),
                pipelines,
            )
        }?;
        Ok(Gpu { pipelines, context })
    }

    /// The device in use.
    pub fn info(&self) -> &DeviceInfo {
        self.context.info()
    }

    /// A handle on the validation messages that outlives the backend (the messages of teardown included).
    pub fn messages(&self) -> std::sync::Arc<std::sync::Mutex<Vec<String>>> {
        self.context.messages()
    }

    /// Validation messages captured so far (empty when validation is off).
    pub fn take_messages(&self) -> Vec<String> {
        self.context.take_messages()
    }

    /// Validates and computes `mesh` on the device. `context` names the mesh in errors.
    pub fn compute(
        &self,
        mesh: &Mesh,
        algorithm: Algorithm,
        context: &str,
    ) -> Result<(Tangents, GpuTimings)> {
        self.compute_overridden(mesh, algorithm, context, &Overrides::default())
    }

    /// [`Gpu::compute`] with the test hooks `overrides` (lower limits, an injected fault).
    #[cfg(feature = "testing")]
    pub fn compute_with(
        &self,
        mesh: &Mesh,
        algorithm: Algorithm,
        context: &str,
        overrides: &LimitOverrides,
    ) -> Result<(Tangents, GpuTimings)> {
        self.compute_overridden(mesh, algorithm, context, overrides)
    }

    pub(super) fn compute_overridden(
        &self,
        mesh: &Mesh,
        algorithm: Algorithm,
        context: &str,
        overrides: &Overrides,
    ) -> Result<(Tangents, GpuTimings)> {
        validate(&mesh.into(), context)?;
        self.pipelines.run(
            algorithm,
            self.context.queue(),
            self.context.queue_family(),
            self.context.timestamp_period(),
            mesh,
            overrides,
        )
    }
}
