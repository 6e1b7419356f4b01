//! Images: the files a glTF reads, embedding them in a GLB output, and the normal map's bytes
//! for the preview.

use super::assembly::Assembly;
use super::uri::{decode_data_uri, percent_decode};
use crate::error::{Error, Result};
use crate::{folder_of, read_capped, resolve_inside, FileId, Scene, ScenePrimitive};
use serde_json::Value;
use std::path::Path;

/// The files the document's images name (those that resolve inside the input's folder), which
/// the writer reads to embed them.
pub(super) fn image_files(path: &Path, json: &Value) -> Vec<FileId> {
    let folder = folder_of(path);
    json["images"]
        .as_array()
        .into_iter()
        .flatten()
        .filter_map(|image| image["uri"].as_str())
        .filter(|uri| !uri.starts_with("data:"))
        .filter_map(percent_decode)
        .filter_map(|decoded| resolve_inside(&folder, &decoded, path, "image").ok())
        .filter_map(|file| FileId::of(&file))
        .collect()
}

/// Moves images that name a file beside the input into the output buffer, so the output is
/// self-contained wherever it is written. Images that cannot be read keep their uri.
pub(super) fn embed_images(
    scene: &Scene,
    json: &mut Value,
    assembly: &mut Assembly,
    warnings: &mut Vec<String>,
) -> Result<()> {
    let folder = folder_of(&scene.path);
    let allowed = allowed_image_types(json);
    let Some(images) = json.get_mut("images").and_then(Value::as_array_mut) else {
        return Ok(());
    };
    // Images that name one file (by identity) share one bufferView: a document may name the
    // same large texture thousands of times.
    let mut embedded: std::collections::HashMap<FileId, (usize, &'static str)> = Default::default();
    for (index, image) in images.iter_mut().enumerate() {
        let Some(uri) = image["uri"].as_str() else {
            continue;
        };
        let what = format!("images[{index}]");
        if uri.starts_with("data:") {
            // A data URI moves into the buffer too: 3/4 of its size, and a GLB must not carry
            // one (the validator's DATA_URI_GLB).
            let Some(bytes) = decode_data_uri(uri) else {
                warnings.push(format!("{what}: malformed data: uri; kept"));
                continue;
            };
            let Some(mime) = image_mime_type(&bytes) else {
                warnings.push(format!("{what}: unknown image type; uri kept"));
                continue;
            };
            if let Some(why) = refused_type(&allowed, index, mime) {
                warnings.push(format!("{what}: {why}; uri kept as the input had it"));
                continue;
            }
            tbn::ensure_memory(
                assembly.blob.len() + bytes.len(),
                &format!("{}: embedding {what}", scene.path.display()),
            )?;
            let view = assembly.push_view(&bytes, None, None);
            let object = image.as_object_mut().expect("images are objects");
            object.remove("uri");
            object.insert("bufferView".into(), view.into());
            object.insert("mimeType".into(), mime.into());
            continue;
        }
        let file = percent_decode(uri)
            .ok_or_else(|| Error::format(&scene.path, format!("{what}: bad uri")))
            .and_then(|decoded| resolve_inside(&folder, &decoded, &scene.path, &what));
        let known = file
            .as_ref()
            .ok()
            .and_then(|f| FileId::of(f))
            .and_then(|id| embedded.get(&id).copied());
        let placed = match known {
            Some(placed) => Ok(Some(placed)),
            None => file
                .and_then(|file| read_capped(&file, 1 << 30))
                .and_then(|(bytes, id)| {
                    let Some(mime) = image_mime_type(&bytes) else {
                        return Ok(None);
                    };
                    if let Some(why) = refused_type(&allowed, index, mime) {
                        return Err(Error::format(&scene.path, format!("{what}: {why}")));
                    }
                    // The output buffer grows by the image (and may move while it does).
                    tbn::ensure_memory(
                        assembly.blob.len() + bytes.len(),
                        &format!("{}: embedding {what}", scene.path.display()),
                    )?;
                    let view = assembly.push_view(&bytes, None, None);
                    embedded.insert(id, (view, mime));
                    Ok(Some((view, mime)))
                }),
        };
        match placed {
            Ok(Some((view, mime))) => {
                let object = image.as_object_mut().expect("images are objects");
                object.remove("uri");
                object.insert("bufferView".into(), view.into());
                object.insert("mimeType".into(), mime.into());
            }
            Ok(None) => warnings.push(format!("{what}: unknown image type; uri kept")),
            Err(e) if e.is_out_of_memory() => return Err(e),
            Err(e) => warnings.push(format!("{e}; uri kept")),
        }
    }
    Ok(())
}

/// For each image, the image types every texture that uses it allows, or `None` when no
/// texture names it: a core `source` takes PNG or JPEG, EXT_texture_webp's WebP,
/// KHR_texture_basisu's KTX2, MSFT_texture_dds's DDS.
fn allowed_image_types(json: &Value) -> Vec<Option<Vec<&'static str>>> {
    let count = json["images"].as_array().map_or(0, Vec::len);
    let mut allowed: Vec<Option<Vec<&'static str>>> = vec![None; count];
    let mut allow = |image: Option<u64>, types: &[&'static str]| {
        let Some(slot) = image.and_then(|i| allowed.get_mut(i as usize)) else {
            return;
        };
        let list = slot.get_or_insert_with(|| types.to_vec());
        list.retain(|t| types.contains(t));
    };
    for texture in json["textures"].as_array().into_iter().flatten() {
        allow(texture["source"].as_u64(), &["image/png", "image/jpeg"]);
        for (extension, types) in [
            ("EXT_texture_webp", &["image/webp"][..]),
            ("KHR_texture_basisu", &["image/ktx2"][..]),
            ("MSFT_texture_dds", &["image/vnd-ms.dds"][..]),
        ] {
            allow(texture["extensions"][extension]["source"].as_u64(), types);
        }
    }
    allowed
}

/// Why image `index`, of type `mime`, cannot be embedded as that type (a texture's reference
/// does not allow it), if it cannot.
fn refused_type(allowed: &[Option<Vec<&str>>], index: usize, mime: &str) -> Option<String> {
    match allowed.get(index) {
        Some(Some(types)) if !types.contains(&mime) => Some(format!(
            "{mime} is not a type its textures' references allow ({})",
            if types.is_empty() {
                "none in common".to_string()
            } else {
                types.join(", ")
            }
        )),
        _ => None,
    }
}

fn image_mime_type(bytes: &[u8]) -> Option<&'static str> {
    if bytes.starts_with(b"\x89PNG") {
        Some("image/png")
    } else if bytes.starts_with(&[0xFF, 0xD8, 0xFF]) {
        Some("image/jpeg")
    } else if bytes.len() > 12 && &bytes[0..4] == b"RIFF" && &bytes[8..12] == b"WEBP" {
        Some("image/webp")
    } else if bytes.starts_with(b"\xABKTX 20") {
        Some("image/ktx2")
    } else {
        None
    }
}

/// How a primitive's material samples its normal texture: what a renderer needs besides the
/// image.
#[derive(Debug, Clone, PartialEq)]
pub struct NormalTexture {
    /// The image's encoded bytes (PNG, JPEG, ...), or why they cannot be had (an image that
    /// comes only from an extension, a missing file).
    pub bytes: std::result::Result<Vec<u8>, String>,
    /// The texture coordinates it samples, per vertex (glTF's v-down), with
    /// KHR_texture_transform applied; `None` when the primitive lacks that set.
    pub texcoords: Option<Vec<[f32; 2]>>,
    /// Which set that is (`TEXCOORD_n`).
    pub tex_coord: u32,
    /// `normalTexture.scale`: the factor on the sampled normal's x and y.
    pub scale: f32,
}

/// The normal texture (core `normalTexture`) of the material of the primitive at `slot`
/// (mesh index, primitive index: `primitive`'s own, or one of [`Scene::copies`] of it), if it
/// has one: its image, its texture coordinates from `primitive`'s attributes (its `texCoord`,
/// or KHR_texture_transform's, transformed by the extension's offset, rotation and scale) and
/// its scale.
pub fn normal_texture(
    scene: &Scene,
    primitive: &ScenePrimitive,
    slot: (usize, usize),
) -> Option<NormalTexture> {
    let json = &scene.json;
    let material = json["meshes"][slot.0]["primitives"][slot.1]["material"].as_u64()?;
    let info = &json["materials"][material as usize]["normalTexture"];
    let texture = info["index"].as_u64()?;
    let transform = &info["extensions"]["KHR_texture_transform"];
    let tex_coord = transform["texCoord"]
        .as_u64()
        .or(info["texCoord"].as_u64())
        .unwrap_or(0) as u32;
    let numbers = |value: &Value, default: [f32; 2]| -> [f32; 2] {
        match value
            .as_array()
            .map(|a| a.iter().filter_map(Value::as_f64).collect::<Vec<_>>())
        {
            Some(v) if v.len() == 2 => [v[0] as f32, v[1] as f32],
            _ => default,
        }
    };
    let offset = numbers(&transform["offset"], [0.0, 0.0]);
    let scale = numbers(&transform["scale"], [1.0, 1.0]);
    let rotation = transform["rotation"].as_f64().unwrap_or(0.0) as f32;
    let (sin, cos) = rotation.sin_cos();
    let texcoords = texcoords(primitive, tex_coord).map(|uvs| {
        uvs.into_iter()
            .map(|[u, v]| {
                // KHR_texture_transform: translation * rotation * scale.
                let (u, v) = (u * scale[0], v * scale[1]);
                [
                    cos * u + sin * v + offset[0],
                    -sin * u + cos * v + offset[1],
                ]
            })
            .collect()
    });
    let bytes = texture_image_bytes(scene, json, texture as usize);
    Some(NormalTexture {
        bytes,
        texcoords,
        tex_coord,
        scale: info["scale"].as_f64().unwrap_or(1.0) as f32,
    })
}

/// `primitive`'s `TEXCOORD_<set>` (glTF's v-down), decoded to floats, if it has that set.
fn texcoords(primitive: &ScenePrimitive, set: u32) -> Option<Vec<[f32; 2]>> {
    let name = format!("TEXCOORD_{set}");
    let attribute = primitive.attributes.iter().find(|a| a.semantic == name)?;
    super::accessors::to_vectors::<2>(attribute, &name, Path::new(""), true).ok()
}

/// The encoded bytes of texture `texture`'s core image, or why they cannot be had.
fn texture_image_bytes(
    scene: &Scene,
    json: &Value,
    texture: usize,
) -> std::result::Result<Vec<u8>, String> {
    let Some(image) = json["textures"][texture]["source"].as_u64() else {
        return Err(format!(
            "textures[{texture}] has its image only in an extension ({})",
            json["textures"][texture]["extensions"]
                .as_object()
                .map(|e| e.keys().cloned().collect::<Vec<_>>().join(", "))
                .unwrap_or_default()
        ));
    };
    image_bytes(scene, json, image as usize)
        .ok_or_else(|| format!("images[{image}] cannot be read"))
}

/// The encoded bytes of image `image`: a bufferView, a base64 `data:` uri, or a file beside
/// the input.
fn image_bytes(scene: &Scene, json: &Value, image: usize) -> Option<Vec<u8>> {
    let image = &json["images"][image];
    if let Some(view) = image["bufferView"].as_u64() {
        let view = &json["bufferViews"][view as usize];
        let buffer = scene.buffers.get(view["buffer"].as_u64()? as usize)?;
        let offset = view["byteOffset"].as_u64().unwrap_or(0) as usize;
        let length = view["byteLength"].as_u64()? as usize;
        return buffer
            .get(offset..offset.checked_add(length)?)
            .map(<[u8]>::to_vec);
    }
    let uri = image["uri"].as_str()?;
    if uri.starts_with("data:") {
        return decode_data_uri(uri);
    }
    let decoded = percent_decode(uri)?;
    let file = resolve_inside(&folder_of(&scene.path), &decoded, &scene.path, "image").ok()?;
    read_capped(&file, 1 << 28).ok().map(|(bytes, _)| bytes)
}
