//! tbn: tangent frames (tangent, bitangent, normal, handedness) for triangle meshes.
//!
//! Two algorithms ([`Algorithm`]): [`mikktspace`] (the default, what normal-map bakers use) and
//! [`lengyel`] (Lengyel's method). Each module is the CPU reference and the specification; the
//! `gpu` module runs the same steps as Vulkan compute passes. Mesh files (OBJ, glTF) are the
//! `tbn-formats` crate's, the command line the `tbn-cli` crate's.
//!
//! Conventions: texture coordinates inside the library are v-up (OBJ); `TANGENT.w` follows glTF,
//! `bitangent = cross(normal, tangent.xyz) * w`; the tangent-space matrix has rows `t`, `n`, `b`.

#![warn(missing_docs)]

pub mod cpu;
pub mod error;
pub mod generate;
#[cfg(feature = "gpu")]
pub mod gpu;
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

pub use cpu::{CpuOptions, Threads};
pub use error::{Error, MeshProblem, Result};
pub use memory::ensure_memory;

/// Which tangent algorithm to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
#[non_exhaustive]
pub enum Algorithm {
    /// MikkTSpace's rules ([`mikktspace`]): matches Blender, Substance, xNormal, Marmoset and
    /// Unity bakes, and the glTF specification's choice for missing tangents.
    #[default]
    Mikktspace,
    /// Lengyel's method: summed face tangents, split at mirror seams ([`lengyel`]).
    Lengyel,
}

impl Algorithm {
    /// Every algorithm, in the order of their C values (`TBN_ALGORITHM_*`).
    pub const ALL: [Algorithm; 2] = [Algorithm::Mikktspace, Algorithm::Lengyel];

    /// The name used on the command line and in reports.
    pub fn name(self) -> &'static str {
        match self {
            Algorithm::Mikktspace => "mikktspace",
            Algorithm::Lengyel => "lengyel",
        }
    }

    /// One line on what the algorithm is, for help texts.
    pub fn summary(self) -> &'static str {
        match self {
            Algorithm::Mikktspace => {
                "MikkTSpace's rules: what Blender, Substance, xNormal, Marmoset and Unity bake with"
            }
            Algorithm::Lengyel => "Lengyel's method: summed face tangents, split at mirror seams",
        }
    }

    /// The algorithm called `name` ([`Algorithm::name`]).
    pub fn from_name(name: &str) -> Option<Algorithm> {
        Algorithm::ALL.into_iter().find(|a| a.name() == name)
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

    /// The most output vertices the algorithm makes for a mesh of `corners` indices and
    /// `vertices` vertices (each split adds at most one vertex per corner for MikkTSpace, one
    /// per vertex for Lengyel's method, whose seams split a vertex in two).
    pub fn max_output_vertices(self, corners: usize, vertices: usize) -> usize {
        match self {
            Algorithm::Mikktspace => vertices.saturating_add(corners),
            Algorithm::Lengyel => vertices.saturating_mul(2),
        }
    }

    /// [`cpu::compute`] with this algorithm on the current pool.
    pub fn compute_cpu<'a>(self, mesh: impl Into<MeshView<'a>>, context: &str) -> Result<Tangents> {
        cpu::compute(mesh, &CpuOptions::new(self), context)
    }
}
pub use mesh::Mesh;
pub use tangents::{Stats, Tangents};
pub use view::{MeshView, Strided, Uvs};

/// The README's code blocks, compiled and run as doctests.
#[cfg(all(doctest, feature = "gpu"))]
#[doc = include_str!("../README.md")]
struct ReadmeDoctests;
