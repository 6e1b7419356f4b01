//! The one CPU entry point ([`compute`]) that Rust callers, the command line and the C API all
//! take: which algorithm, on which threads, after the memory check the C header promises.

use crate::error::Result;
use crate::tangents::Tangents;
use crate::view::MeshView;
use crate::{memory, parallel, Algorithm};

/// Where a CPU call runs its steps. Results are the same bits on every choice.
#[derive(Debug, Clone, Copy, Default)]
#[non_exhaustive]
pub enum Threads<'a> {
    /// rayon's current pool: the global one (started on first use), or the pool whose
    /// `install` the call runs inside. Without the `parallel` feature, the calling thread.
    /// With either pool, a MikkTSpace mesh of fewer than 131,072 corners runs on the calling
    /// thread: waking the workers for each step costs more than they save there.
    #[default]
    CurrentPool,
    /// Every step on the calling thread: no thread is started or woken (engines that run the
    /// call as one job of their own job system).
    Calling,
    /// The caller's rayon pool (small MikkTSpace meshes as with [`Threads::CurrentPool`]).
    #[cfg(feature = "parallel")]
    Pool(&'a rayon::ThreadPool),
    #[doc(hidden)]
    #[cfg(not(feature = "parallel"))]
    _Borrowed(std::marker::PhantomData<&'a ()>),
}

/// What a CPU call does.
#[derive(Debug, Clone, Copy, Default)]
#[non_exhaustive]
pub struct CpuOptions<'a> {
    /// The tangent algorithm.
    pub algorithm: Algorithm,
    /// Where its steps run.
    pub threads: Threads<'a>,
}

impl<'a> CpuOptions<'a> {
    /// `algorithm` on the current pool.
    pub fn new(algorithm: Algorithm) -> Self {
        CpuOptions {
            algorithm,
            threads: Threads::CurrentPool,
        }
    }

    /// These options with the steps run where `threads` says.
    pub fn on(self, threads: Threads<'a>) -> Self {
        CpuOptions { threads, ..self }
    }
}

/// Validates `mesh` and computes its tangents on the CPU as `options` say. `context` names it in
/// errors; [`crate::Error::OutOfMemory`] when the system refuses
/// its working memory (checked before anything is allocated).
///
/// `mesh` is a [`&Mesh`](crate::Mesh) or a [`MeshView`] of buffers that live elsewhere (an
/// engine's interleaved vertices, read where they lie).
pub fn compute<'a>(
    mesh: impl Into<MeshView<'a>>,
    options: &CpuOptions,
    context: &str,
) -> Result<Tangents> {
    let mesh = mesh.into();
    let algorithm = options.algorithm;
    memory::ensure_memory(
        algorithm.cpu_working_memory(mesh.triangle_count(), mesh.vertex_count()),
        &format!("{context}: {} on the CPU", algorithm.name()),
    )?;
    let descriptor = algorithm.descriptor();
    let run = || (descriptor.compute)(mesh, context);
    if mesh.indices.len() < descriptor.parallel_from_corners {
        return parallel::on_calling_thread(run);
    }
    match options.threads {
        Threads::CurrentPool => run(),
        Threads::Calling => parallel::on_calling_thread(run),
        #[cfg(feature = "parallel")]
        Threads::Pool(pool) => pool.install(run),
        #[cfg(not(feature = "parallel"))]
        Threads::_Borrowed(_) => run(),
    }
}

impl Algorithm {
    /// [`compute`] with this algorithm on the current pool.
    pub fn compute_cpu<'a>(self, mesh: impl Into<MeshView<'a>>, context: &str) -> Result<Tangents> {
        compute(mesh, &CpuOptions::new(self), context)
    }
}

/// The vector instructions the CPU reference's batched kernels use on this machine: `"avx2"`
/// (256-bit registers, where the CPU has AVX2) or `"baseline"` (SSE2 on x86_64, NEON on
/// aarch64, scalar code elsewhere). The results are the same bits with either;
/// `TBN_SIMD=baseline` in the environment selects the baseline.
pub fn cpu_lanes() -> &'static str {
    crate::lanes::in_use()
}
