//! Mesh files: their [`Error`], the scene model shared by the loaders and the writer, input limits, safe file
//! access inside the input's folder, and the checks before a write. Each concern is a file:
//! `scene` (the model), `attributes`, `limits`, `load` (the format table), `paths`,
//! `messages`; the formats are `gltf` and `obj` (with `obj_materials`), meshopt streams
//! `meshopt`, atomic writes `files`.

mod attributes;
mod error;
mod files;
mod gltf;
mod limits;
mod load;
mod meshopt;
mod messages;
mod obj;
mod obj_materials;
mod paths;
mod scene;

pub use attributes::{tangent_problem, RawAttribute, Sparse};
pub use error::{Error, Result};
pub use files::{file_size_limit_as_error, remove_temporary_files_on_signals, FileId};
pub(crate) use files::{folder_of, read_capped};
pub use gltf::{
    accessor_vectors, normal_texture, write_gltf, write_gltf_consuming,
    write_gltf_without_tangents, NormalTexture,
};
pub use limits::Limits;
pub use load::{load, load_bytes};
pub use meshopt::Compression;
pub(crate) use messages::{guarded, name_for_message};
pub use messages::{install_panic_hook, printable};
pub(crate) use paths::resolve_inside;
pub use paths::{check_output, write_file};
pub(crate) use scene::new_gltf_json;
pub use scene::{flip_v, scene_from_mesh, PrimitiveCopy, Scene, ScenePrimitive, TangentPolicy};
