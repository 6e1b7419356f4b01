//! tbn: tangent frames (tangent, bitangent, normal, handedness) for triangle meshes.
//!
//! The [`lengyel`] module is the CPU reference and the specification; the `gpu` module runs the
//! same math as Vulkan compute passes. [`io`] reads OBJ and glTF and writes glTF.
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
pub use lengyel::{Stats, Tangents};
pub use mesh::Mesh;

/// The README's code blocks, compiled and run as doctests.
#[cfg(all(doctest, feature = "gpu"))]
#[doc = include_str!("../README.md")]
struct ReadmeDoctests;
