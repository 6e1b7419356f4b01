//! tbn: tangent frames (tangent, bitangent, normal, handedness) for triangle meshes.
//!
//! Two algorithms ([`Algorithm`]): [`mikktspace`] (the default, what normal-map bakers use) and
//! [`lengyel`] (Lengyel's method). Each module is the CPU reference and the specification; the
//! `gpu` module runs the same steps as Vulkan compute passes. [`io`] reads OBJ and glTF and
//! writes glTF.
//!
//! Conventions: texture coordinates inside the library are v-up (OBJ); `TANGENT.w` follows glTF,
//! `bitangent = cross(normal, tangent.xyz) * w`; the tangent-space matrix has rows `t`, `n`, `b`.

#![warn(missing_docs)]

pub mod error;
pub mod generate;
#[cfg(feature = "gpu")]
pub mod gpu;
#[cfg(feature = "cli")]
pub mod io;
pub mod lengyel;
pub mod math;
pub mod memory;
pub mod mesh;
pub mod mikktspace;
pub mod morph;
pub mod normals;
pub mod packing;
pub(crate) mod parallel;
pub mod tangents;
pub mod view;

pub use error::{Error, MeshProblem, Result};
pub use memory::ensure_memory;

/// Which tangent algorithm to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum Algorithm {
    /// MikkTSpace's rules ([`mikktspace`]): matches Blender, Substance, xNormal, Marmoset and
    /// Unity bakes, and the glTF specification's choice for missing tangents.
    #[default]
    #[cfg_attr(
        feature = "cli",
        value(
            help = "MikkTSpace's rules: what Blender, Substance, xNormal, Marmoset and Unity bake with"
        )
    )]
    Mikktspace,
    /// Lengyel's method: summed face tangents, split at mirror seams ([`lengyel`]).
    #[cfg_attr(
        feature = "cli",
        value(help = "Lengyel's method: summed face tangents, split at mirror seams")
    )]
    Lengyel,
}

impl Algorithm {
    /// The name used on the command line and in reports.
    pub fn name(self) -> &'static str {
        match self {
            Algorithm::Mikktspace => "mikktspace",
            Algorithm::Lengyel => "lengyel",
        }
    }

    /// An upper bound on the memory the CPU backend allocates for a mesh (the sum of its
    /// per-face and per-vertex arrays, inputs excluded).
    pub fn cpu_working_memory(self, triangles: usize, vertices: usize) -> usize {
        let (per_triangle, per_vertex) = match self {
            // Adjacency (twice when vertices weld), face infos, neighbours, orientation, corner
            // frames (only when vertices weld, so an upper bound), the assembly's corner
            // outputs, output indices; offsets, normals, weld order (sorted into a copy),
            // output vertices.
            Algorithm::Mikktspace => (152, 64),
            // Face records, output indices, the adjacency when some normal is zero; normals,
            // the -1 sums, output vertices, their sources and flags, split lookup, offsets.
            Algorithm::Lengyel => (48, 72),
        };
        triangles
            .saturating_mul(per_triangle)
            .saturating_add(vertices.saturating_mul(per_vertex))
    }

    /// Validates `mesh` and computes its tangents on the CPU. `context` names it in errors;
    /// [`Error::OutOfMemory`] when the system refuses [`Algorithm::cpu_working_memory`].
    ///
    /// `mesh` is a [`&Mesh`](Mesh) or a [`MeshView`] of buffers that live elsewhere (an engine's
    /// interleaved vertices, read where they lie).
    pub fn compute_cpu<'a>(self, mesh: impl Into<MeshView<'a>>, context: &str) -> Result<Tangents> {
        let mesh = mesh.into();
        memory::touch_worker_heaps();
        memory::ensure_memory(
            self.cpu_working_memory(mesh.triangle_count(), mesh.vertex_count()),
            &format!("{context}: {} on the CPU", self.name()),
        )?;
        match self {
            Algorithm::Mikktspace => mikktspace::compute(mesh, context),
            Algorithm::Lengyel => lengyel::compute(mesh, context),
        }
    }
}
pub use mesh::Mesh;
pub use tangents::{Stats, Tangents};
pub use view::{MeshView, Strided, Uvs};

/// The README's code blocks, compiled and run as doctests.
#[cfg(all(doctest, feature = "gpu"))]
#[doc = include_str!("../README.md")]
struct ReadmeDoctests;
