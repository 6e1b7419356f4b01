//! tbn: tangent frames (tangent, bitangent, normal, handedness) for triangle meshes.
//!
//! Two algorithms ([`Algorithm`]): [`mikktspace`] (the default, what normal-map bakers use) and
//! [`lengyel`] (the seed's formula). Each module is the CPU reference and the specification; the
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
pub mod mesh;
pub mod mikktspace;

pub use error::{Error, MeshProblem, Result};

/// Which tangent algorithm to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
pub enum Algorithm {
    /// MikkTSpace's rules ([`mikktspace`]): matches Blender, Substance, xNormal, Marmoset and
    /// Unity bakes, and the glTF specification's choice for missing tangents.
    #[default]
    Mikktspace,
    /// Lengyel's method from the seed's formula ([`lengyel`]).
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

    /// Validates `mesh` and computes its tangents on the CPU. `context` names it in errors.
    pub fn compute_cpu(self, mesh: &Mesh, context: &str) -> Result<Tangents> {
        match self {
            Algorithm::Mikktspace => mikktspace::compute(mesh, context),
            Algorithm::Lengyel => lengyel::compute(mesh, context),
        }
    }
}
pub use lengyel::{Stats, Tangents};
pub use mesh::Mesh;

/// The README's code blocks, compiled and run as doctests.
#[cfg(all(doctest, feature = "gpu"))]
#[doc = include_str!("../README.md")]
struct ReadmeDoctests;
