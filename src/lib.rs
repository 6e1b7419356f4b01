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

mod algorithm;
mod cpu;
mod error;
pub mod generate;
#[cfg(feature = "gpu")]
pub mod gpu;
mod lanes;
pub mod lengyel;
pub mod math;
mod memory;
mod mesh;
pub mod mikktspace;
pub mod morph;
pub mod normals;
pub mod packing;
mod parallel;
mod tangents;
mod view;

pub use algorithm::Algorithm;
pub use cpu::{compute, cpu_lanes, CpuOptions, Threads};
pub use error::{Error, MeshProblem, Result};
pub use memory::{address_space_limit, ensure_memory, ensure_room_for_threads};
pub use mesh::Mesh;
pub use tangents::{angle_degrees, MorphTangents, Stats, Tangents};
pub use view::{Attribute, MeshView, Strided, Uvs};

/// The README's code blocks, compiled and run as doctests.
#[cfg(all(doctest, feature = "gpu"))]
#[doc = include_str!("../README.md")]
struct ReadmeDoctests;
