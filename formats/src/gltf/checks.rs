//! What is checked before anything is read: extensions tbn cannot read, and references the
//! `gltf` crate's validation does not cover.

use crate::error::{Error, Result};
use serde_json::Value;
use std::path::Path;

/// Required extensions that change how geometry is stored, which tbn cannot read (meshopt's
/// it decodes, `crate::meshopt`).
const UNREADABLE_EXTENSIONS: &[&str] = &["KHR_draco_mesh_compression"];

/// Refuses, before anything else is read, what tbn cannot carry through faithfully: a required
/// extension it does not know (a loader must refuse those), and compressed geometry (decoding
/// it is not supported yet; keeping it beside re-split attributes would leave stale data).
pub(super) fn check_extensions(path: &Path, json: &Value) -> Result<()> {
    let name = |e: &Value| crate::name_for_message(e.as_str().unwrap_or("?"));
    for extension in json["extensionsRequired"].as_array().into_iter().flatten() {
        let text = extension.as_str().unwrap_or("");
        if UNREADABLE_EXTENSIONS.contains(&text) {
            return Err(Error::format(
                path,
                format!("extensionsRequired names {text}, which tbn cannot decode (decompress the file first)"),
            ));
        }
        if crate::meshopt::NAMES.contains(&text) {
            continue; // decoded as the buffers load
        }
        if !names_no_binary_data(text) {
            return Err(Error::format(
                path,
                format!(
                    "extensionsRequired names {}, which tbn does not support",
                    name(extension)
                ),
            ));
        }
    }
    for (m, mesh) in json["meshes"].as_array().into_iter().flatten().enumerate() {
        for (p, primitive) in mesh["primitives"]
            .as_array()
            .into_iter()
            .flatten()
            .enumerate()
        {
            if let Some(used) = compression_of(primitive) {
                return Err(Error::format(
                    path,
                    format!("mesh {m} primitive {p} is compressed with {used}, which tbn cannot decode (decompress the file first)"),
                ));
            }
        }
    }
    for (v, view) in json["bufferViews"]
        .as_array()
        .into_iter()
        .flatten()
        .enumerate()
    {
        if let Some(used) = compression_of(view) {
            return Err(Error::format(
                path,
                format!("bufferViews[{v}] is compressed with {used}, which tbn cannot decode (decompress the file first)"),
            ));
        }
    }
    Ok(())
}

/// The compression extension (Draco, meshopt) an object of the document uses, if any.
fn compression_of(object: &Value) -> Option<&str> {
    object["extensions"]
        .as_object()?
        .keys()
        .map(String::as_str)
        .find(|k| UNREADABLE_EXTENSIONS.contains(k))
}

/// Checks the accessor references of every primitive, which gltf-json's validation indexes
/// without checking (it panics on a POSITION naming a missing accessor; found by fuzzing).
pub(super) fn check_primitive_references(path: &Path, json: &Value) -> Result<()> {
    let accessors = json["accessors"].as_array().map_or(0, Vec::len) as u64;
    for (m, mesh) in json["meshes"].as_array().into_iter().flatten().enumerate() {
        for (p, primitive) in mesh["primitives"]
            .as_array()
            .into_iter()
            .flatten()
            .enumerate()
        {
            let here = format!("meshes[{m}].primitives[{p}]");
            let mut references: Vec<(String, &Value)> = Vec::new();
            for (semantic, index) in primitive["attributes"].as_object().into_iter().flatten() {
                references.push((format!("attributes.{semantic}"), index));
            }
            for (t, target) in primitive["targets"]
                .as_array()
                .into_iter()
                .flatten()
                .enumerate()
            {
                for (semantic, index) in target.as_object().into_iter().flatten() {
                    references.push((format!("targets[{t}].{semantic}"), index));
                }
            }
            if let Some(index) = primitive.get("indices") {
                references.push(("indices".into(), index));
            }
            for (what, index) in references {
                match index.as_u64() {
                    Some(i) if i < accessors => {}
                    _ => {
                        return Err(Error::format(
                            path,
                            format!("invalid glTF: {here}.{what}: accessor {index} does not exist"),
                        ))
                    }
                }
            }
        }
    }
    Ok(())
}

/// Top-level properties left out of gltf-json's checks: extensions change their core fields.
pub(super) const RELAXED_PROPERTIES: [&str; 1] = ["animations"];

/// The references of every animation (samplers to accessors, channels to samplers and, when
/// they name one, to a node), which tbn renumbers and must therefore be able to follow.
pub(super) fn check_animation_references(path: &Path, json: &Value) -> Result<()> {
    let count = |key: &str| json[key].as_array().map_or(0, Vec::len) as u64;
    let (accessors, nodes) = (count("accessors"), count("nodes"));
    let Some(animations) = json.get("animations") else {
        return Ok(());
    };
    let bad = |what: String| Err(Error::format(path, format!("invalid glTF: {what}")));
    let Some(animations) = animations.as_array() else {
        return bad("animations is not an array".into());
    };
    for (a, animation) in animations.iter().enumerate() {
        let samplers = animation["samplers"]
            .as_array()
            .map_or(&[][..], Vec::as_slice);
        for (s, sampler) in samplers.iter().enumerate() {
            for key in ["input", "output"] {
                if sampler[key].as_u64().is_none_or(|i| i >= accessors) {
                    return bad(format!(
                        "animations[{a}].samplers[{s}].{key} names no accessor"
                    ));
                }
            }
        }
        for (c, channel) in animation["channels"]
            .as_array()
            .into_iter()
            .flatten()
            .enumerate()
        {
            if channel["sampler"]
                .as_u64()
                .is_none_or(|i| i >= samplers.len() as u64)
            {
                return bad(format!(
                    "animations[{a}].channels[{c}].sampler names no sampler"
                ));
            }
            let node = &channel["target"]["node"];
            if !node.is_null() && node.as_u64().is_none_or(|n| n >= nodes) {
                return bad(format!(
                    "animations[{a}].channels[{c}].target.node names no node"
                ));
            }
        }
    }
    Ok(())
}

/// The `gltf` crate's reference and enum checks on `root` (read from `json`); unknown required
/// extensions are left to tbn's own check (it passes them through).
pub(super) fn validate(path: &Path, root: &gltf::json::Root, json: &Value) -> Result<()> {
    use gltf::json::validation::{Error as ValidationError, Validate};
    let mut first: Option<String> = None;
    // gltf-json's validation itself panics on some dangling references (a POSITION naming a
    // missing accessor); such a panic is reported as the invalid reference it is.
    crate::guarded(|| {
        root.validate(root, gltf::json::Path::new, &mut |where_, error| {
            if first.is_some() || error == ValidationError::Unsupported {
                return;
            }
            let place = where_().to_string();
            // An accessor with no bufferView is valid glTF (zeros, or sparse over zeros);
            // gltf-json calls it missing data. The accessor reader checks it instead.
            let zero_filled = error == ValidationError::Missing
                && place.starts_with("accessors[")
                && place.ends_with("].bufferView");
            // A texture whose image comes only from an extension (EXT_texture_webp,
            // KHR_texture_basisu, MSFT_texture_dds) has no core source: valid glTF, and tbn
            // carries it through unchanged.
            let extension_image = error == ValidationError::Missing
                && place.starts_with("textures[")
                && place.ends_with("].source")
                && texture_index(&place).is_some_and(|t| {
                    json["textures"][t]["extensions"]
                        .as_object()
                        .is_some_and(|e| e.values().any(|ext| ext.get("source").is_some()))
                });
            if !zero_filled && !extension_image {
                first = Some(format!("{place}: {error}"));
            }
        })
    })
    .map_err(|panic| {
        Error::format(
            path,
            format!("invalid glTF: a reference points at a missing object ({panic})"),
        )
    })?;
    match first {
        Some(message) => Err(Error::format(path, format!("invalid glTF: {message}"))),
        None => Ok(()),
    }
}

/// `N` of a `textures[N]...` path.
fn texture_index(place: &str) -> Option<usize> {
    place
        .strip_prefix("textures[")?
        .split(']')
        .next()?
        .parse()
        .ok()
}

/// Extensions that name no accessor, bufferView or buffer: a file using only these has all its
/// references to binary data in the places [`visit_accessor_references`] and
/// [`visit_view_references`] know.
pub(super) fn names_no_binary_data(extension: &str) -> bool {
    extension.starts_with("KHR_materials_")
        || [
            "KHR_texture_transform",
            "KHR_lights_punctual",
            "KHR_mesh_quantization",
            "KHR_texture_basisu",
            "KHR_xmp_json_ld",
            "EXT_texture_webp",
            "EXT_texture_avif",
        ]
        .contains(&extension)
}

/// Every image names its data once: a `uri`, or a `bufferView` with the `mimeType` the
/// specification requires beside it. tbn copies images as they are, and readers (the `gltf`
/// crate among them) fail on one with neither, so such a file is refused, as the Khronos
/// validator refuses it.
pub(super) fn check_images(path: &Path, json: &Value) -> Result<()> {
    let Some(images) = json.get("images") else {
        return Ok(());
    };
    let bad = |what: String| Err(Error::format(path, format!("invalid glTF: {what}")));
    let Some(images) = images.as_array() else {
        return bad("images is not an array".into());
    };
    for (i, image) in images.iter().enumerate() {
        match (image.get("uri"), image.get("bufferView")) {
            (Some(_), None) => {}
            (None, Some(_)) if image.get("mimeType").is_some() => {}
            (None, Some(_)) => return bad(format!("images[{i}] has a bufferView but no mimeType")),
            (None, None) => return bad(format!("images[{i}] has neither a uri nor a bufferView")),
            (Some(_), Some(_)) => {
                return bad(format!("images[{i}] has both a uri and a bufferView"))
            }
        }
    }
    Ok(())
}
