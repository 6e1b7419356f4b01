//! Loading a mesh file: the format table (by extension, then by content).

use crate::error::{Error, Result};
use crate::{gltf, obj, read_capped, Limits, Scene};
use std::path::Path;

/// Loads an OBJ, glTF or GLB file (by extension, then by content).
pub fn load(path: &Path, limits: &Limits) -> Result<Scene> {
    let (bytes, id) = read_capped(path, limits.max_file_bytes)?;
    let mut scene = load_contents(path, std::borrow::Cow::Owned(bytes), limits)?;
    scene.reads.push(id);
    Ok(scene)
}

/// Loads a file's contents already in memory; `path` names it in errors, picks the format by
/// extension, and its folder is where referenced files (buffers, MTL) are looked up.
pub fn load_bytes(path: &Path, bytes: &[u8], limits: &Limits) -> Result<Scene> {
    load_contents(path, std::borrow::Cow::Borrowed(bytes), limits)
}

fn load_contents(path: &Path, bytes: std::borrow::Cow<'_, [u8]>, limits: &Limits) -> Result<Scene> {
    // The scene holds the file's data about three times over while it is built (buffers,
    // attributes, the math input).
    tbn::ensure_memory(
        bytes.len().saturating_mul(3),
        &format!("{}: loading", path.display()),
    )?;
    let extension = path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    let mut scene = match extension.as_str() {
        "obj" => obj::load(path, &bytes, limits),
        "gltf" | "glb" => gltf::load(path, bytes, limits),
        _ if bytes.starts_with(b"glTF") || bytes.trim_ascii_start().starts_with(b"{") => {
            gltf::load(path, bytes, limits)
        }
        _ => Err(Error::format(
            path,
            "unknown file type (expected .obj, .gltf or .glb)",
        )),
    }?;
    crate::scene::repair_scene_normals(&mut scene);
    Ok(scene)
}
