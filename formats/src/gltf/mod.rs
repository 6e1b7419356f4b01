//! glTF 2.0 in and out. Reading: a strict GLB parser, the `gltf` crate's validation of every
//! reference, buffer uris confined to the input's folder, and bounds-checked accessor reads
//! (sparse included). Writing: the input's JSON kept whole (materials, nodes, skins,
//! animations, extras, extensions), its buffers merged into one, and new accessors for each
//! processed primitive with every attribute and morph target remapped to the split vertices.
//!
//! Reading: `glb` (the container), `checks` (before anything is read), `read` (buffers and
//! primitives), `accessors` (typed, bounds-checked reads). Writing: `kept` (what of the input
//! stays, renumbered), `assembly` (the new views and accessors), `images`, `write`.

mod accessors;
mod assembly;
mod checks;
mod compressed;
mod glb;
mod images;
mod kept;
mod read;
mod uri;
mod write;

pub use accessors::accessor_vectors;
pub(crate) use accessors::{texture_coordinates, to_vectors, uses_quantization};
pub use images::{normal_texture, NormalTexture};
pub(crate) use read::load;
pub(super) use uri::percent_encode;
pub use write::{write_gltf, write_gltf_consuming, write_gltf_without_tangents};

const FLOAT: u32 = 5126;
const ARRAY_BUFFER: u32 = 34962;
const ELEMENT_ARRAY_BUFFER: u32 = 34963;
