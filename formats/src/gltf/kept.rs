//! What of the input the output keeps: the accessors and views still referenced (renumbered)
//! and where the binary data goes.

use super::accessors::get_usize;
use super::assembly::output_buffer;
use super::assembly::{Assembly, Entry};
use super::checks::names_no_binary_data;
use super::uri::percent_decode;
use crate::error::{Error, Result};
use crate::meshopt::Stream;
use crate::{folder_of, read_capped, FileId, Scene};
use serde_json::Value;
use std::path::{Path, PathBuf};

/// Where a `.gltf` output's buffer goes.
pub(super) struct BinPlan {
    /// A name beside the output that does not exist yet: `<stem>.bin`, else `<stem>-<n>.bin`.
    pub(super) path: PathBuf,
    /// Its file name, which the `.gltf` names.
    pub(super) name: String,
    /// The buffers of the tbn output being replaced, removed once the new one is in place.
    pub(super) stale: Vec<PathBuf>,
    /// Said when `<stem>.bin` belongs to something else and another name was taken.
    pub(super) warning: Option<String>,
}

pub(super) fn plan_bin(output: &Path, reads: &[FileId]) -> Result<BinPlan> {
    let folder = folder_of(output);
    let stem = output
        .file_stem()
        .and_then(|s| s.to_str())
        .ok_or_else(|| Error::Usage(format!("{}: no file name", output.display())))?;
    let stale = buffers_of_previous_output(output, reads);
    let taken = |path: &Path| std::fs::symlink_metadata(path).is_ok();
    let plain = format!("{stem}.bin");
    let (name, path) = (0..1000)
        .map(|n| match n {
            0 => plain.clone(),
            n => format!("{stem}-{n}.bin"),
        })
        .map(|name| {
            let path = folder.join(&name);
            (name, path)
        })
        .find(|(_, path)| !taken(path))
        .ok_or_else(|| {
            Error::Usage(format!(
                "{}: {stem}.bin to {stem}-999.bin all exist; write .glb or to another name",
                output.display()
            ))
        })?;
    let plain_path = folder.join(&plain);
    let warning = (path != plain_path && !stale.contains(&plain_path)).then(|| {
        format!(
            "{} exists and is not this output's buffer; left it alone and wrote {}",
            plain_path.display(),
            path.display()
        )
    });
    Ok(BinPlan {
        path,
        name,
        stale,
        warning,
    })
}

/// The `.bin` files beside `output` that an existing `.gltf` at `output` names, under a name tbn
/// would give it (`<stem>.bin`, `<stem>-<n>.bin`) and not read by the input: what replacing that
/// output leaves unused.
fn buffers_of_previous_output(output: &Path, reads: &[FileId]) -> Vec<PathBuf> {
    let folder = folder_of(output);
    let Ok((bytes, _)) = read_capped(output, 64 << 20) else {
        return Vec::new();
    };
    let Ok(json) = serde_json::from_slice::<Value>(&bytes) else {
        return Vec::new();
    };
    let stem = output
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or_default();
    // Only the names tbn gives a buffer: another `.gltf` may share a differently named one.
    let named_by_tbn = |name: &str| {
        name.strip_prefix(stem)
            .and_then(|rest| rest.strip_suffix(".bin"))
            .is_some_and(|n| {
                n.is_empty()
                    || n.strip_prefix('-')
                        .is_some_and(|d| !d.is_empty() && d.bytes().all(|b| b.is_ascii_digit()))
            })
    };
    json["buffers"]
        .as_array()
        .into_iter()
        .flatten()
        .filter_map(|b| b["uri"].as_str())
        .filter_map(percent_decode)
        .filter(|name| named_by_tbn(name) && !name.contains(['/', '\\', ':']))
        .map(|name| folder.join(name))
        .filter(|path| {
            std::fs::symlink_metadata(path).is_ok_and(|m| m.is_file())
                && FileId::of(path).is_some_and(|id| !reads.contains(&id))
        })
        .collect()
}

/// Calls `visit` on every accessor reference of the core glTF schema: primitive attributes,
/// indices and morph targets, skins' inverse bind matrices, animation samplers.
fn visit_accessor_references(json: &mut Value, visit: &mut impl FnMut(&mut Value)) {
    if let Some(meshes) = json.get_mut("meshes").and_then(Value::as_array_mut) {
        for primitive in meshes
            .iter_mut()
            .filter_map(|m| m.get_mut("primitives").and_then(Value::as_array_mut))
            .flatten()
        {
            if let Some(attributes) = primitive
                .get_mut("attributes")
                .and_then(Value::as_object_mut)
            {
                attributes.values_mut().for_each(&mut *visit);
            }
            if let Some(indices) = primitive.get_mut("indices") {
                visit(indices);
            }
            if let Some(targets) = primitive.get_mut("targets").and_then(Value::as_array_mut) {
                targets
                    .iter_mut()
                    .filter_map(Value::as_object_mut)
                    .for_each(|t| t.values_mut().for_each(&mut *visit));
            }
        }
    }
    if let Some(skins) = json.get_mut("skins").and_then(Value::as_array_mut) {
        skins
            .iter_mut()
            .filter_map(|s| s.get_mut("inverseBindMatrices"))
            .for_each(&mut *visit);
    }
    if let Some(animations) = json.get_mut("animations").and_then(Value::as_array_mut) {
        for sampler in animations
            .iter_mut()
            .filter_map(|a| a.get_mut("samplers").and_then(Value::as_array_mut))
            .flatten()
        {
            for key in ["input", "output"] {
                if let Some(reference) = sampler.get_mut(key) {
                    visit(reference);
                }
            }
        }
    }
}

/// Calls `visit` on every bufferView reference of `accessors` (including sparse ones) and of
/// the document's images.
fn visit_view_references(
    accessors: &mut [Value],
    json: &mut Value,
    visit: &mut impl FnMut(&mut Value),
) {
    for accessor in accessors.iter_mut() {
        if let Some(view) = accessor.get_mut("bufferView") {
            visit(view);
        }
        if let Some(sparse) = accessor.get_mut("sparse") {
            for part in ["indices", "values"] {
                if let Some(view) = sparse.get_mut(part).and_then(|p| p.get_mut("bufferView")) {
                    visit(view);
                }
            }
        }
    }
    if let Some(images) = json.get_mut("images").and_then(Value::as_array_mut) {
        images
            .iter_mut()
            .filter_map(|i| i.get_mut("bufferView"))
            .for_each(&mut *visit);
    }
}

/// Which of `count` items the references that `visit_all` reaches name.
fn referenced(count: usize, visit_all: impl FnOnce(&mut dyn FnMut(&mut Value))) -> Vec<bool> {
    let mut used = vec![false; count];
    visit_all(&mut |reference: &mut Value| {
        if let Some(index) = reference.as_u64().filter(|&i| (i as usize) < count) {
            used[index as usize] = true;
        }
    });
    used
}

/// New indices for the items marked in `used`, in their old order.
fn renumbering(used: &[bool]) -> Vec<Option<usize>> {
    let mut next = 0;
    used.iter()
        .map(|&u| {
            u.then(|| {
                next += 1;
                next - 1
            })
        })
        .collect()
}

/// Rewrites a reference through `map` (references that were already invalid stay as they are;
/// the loader refused files whose primitives have them).
fn renumber(reference: &mut Value, map: &[Option<usize>]) {
    if let Some(Some(new)) = reference.as_u64().and_then(|i| map.get(i as usize)) {
        *reference = (*new).into();
    }
}

/// Starts the output's buffer with the input data it still needs, and `json`'s accessors and
/// bufferViews with theirs, renumbered. When the document uses only extensions that
/// [`names_no_binary_data`], that is the bufferViews still referenced (by accessors other than
/// the replaced primitives' and by images), each at its old offset modulo 16 so every accessor
/// keeps its alignment; the replaced attributes are dropped. Otherwise every input buffer is
/// copied whole, as it is. `extra` is the room to reserve for the new data.
/// A kept bufferView: its JSON, its bytes in the input (the encoded stream for a compressed
/// one), their offset there, and its stream when it is written compressed.
type KeptView<'a> = (Value, &'a [u8], usize, Option<&'a Stream>);

/// The stream input bufferView `index` was decoded from, when the output is compressed.
fn compressed_stream(scene: &Scene, index: usize) -> Option<&Stream> {
    scene.compression.as_ref()?.views.get(index)?.as_ref()
}

/// Makes `view` the compressed view it was in the input: its encoded bytes at `encoded_at` of
/// the blob, its decoded bytes in the fallback buffer.
fn keep_compressed(assembly: &mut Assembly, view: &mut Value, stream: &Stream, encoded_at: usize) {
    let length = stream.count * stream.stride;
    view["buffer"] = 1.into();
    view["byteOffset"] = assembly.reserve_fallback(length, stream.extension).into();
    view["byteLength"] = length.into();
    view["extensions"][stream.extension] = stream.extension_json(encoded_at);
}

pub(super) fn keep_input_data(scene: &Scene, json: &mut Value, extra: usize) -> Result<Assembly> {
    let mut accessors = json
        .get_mut("accessors")
        .and_then(Value::as_array_mut)
        .map(std::mem::take)
        .unwrap_or_default();
    let views = json
        .get_mut("bufferViews")
        .and_then(Value::as_array_mut)
        .map(std::mem::take)
        .unwrap_or_default();
    let prunable = json["extensionsUsed"]
        .as_array()
        .into_iter()
        .flatten()
        .all(|e| e.as_str().is_some_and(names_no_binary_data));
    if !prunable {
        // A compressed output keeps the input's compressed streams, so the buffers holding
        // their decoded bytes are not copied.
        let copied = scene
            .compression
            .as_ref()
            .map_or(scene.buffers.len(), |c| c.file_buffers);
        let mut assembly = Assembly::new(
            output_buffer(
                scene,
                scene.buffers[..copied]
                    .iter()
                    .map(|b| b.len() + 16)
                    .sum::<usize>()
                    + extra,
            )?,
            views.len(),
            accessors,
        );
        let mut bases = Vec::with_capacity(copied);
        for data in &scene.buffers[..copied] {
            while assembly.blob.len() % 16 != 0 {
                assembly.blob.push(0);
            }
            bases.push(assembly.blob.len());
            assembly.blob.extend_from_slice(data);
        }
        for (index, mut view) in views.into_iter().enumerate() {
            if let Some(stream) = compressed_stream(scene, index) {
                let encoded_at = bases[stream.buffer] + stream.offset;
                keep_compressed(&mut assembly, &mut view, stream, encoded_at);
            } else {
                let buffer = get_usize(&view, "buffer").unwrap_or(0);
                let offset = get_usize(&view, "byteOffset").unwrap_or(0);
                view["buffer"] = 0.into();
                view["byteOffset"] = (bases.get(buffer).copied().unwrap_or(0) + offset).into();
            }
            assembly.views.push(Entry::Kept(view));
        }
        return Ok(assembly);
    }
    let accessor_map = renumbering(&referenced(accessors.len(), |visit| {
        visit_accessor_references(json, &mut |r| visit(r))
    }));
    visit_accessor_references(json, &mut |r| renumber(r, &accessor_map));
    let mut accessors: Vec<Value> = accessors
        .drain(..)
        .zip(&accessor_map)
        .filter_map(|(accessor, new)| new.map(|_| accessor))
        .collect();
    let view_map = renumbering(&referenced(views.len(), |visit| {
        visit_view_references(&mut accessors, json, &mut |r| visit(r))
    }));
    visit_view_references(&mut accessors, json, &mut |r| renumber(r, &view_map));
    let kept: Vec<KeptView> = views
        .into_iter()
        .zip(&view_map)
        .enumerate()
        .filter(|(_, (_, new))| new.is_some())
        .map(|(index, (view, _))| {
            let (buffer, offset, length) = match compressed_stream(scene, index) {
                Some(stream) => (stream.buffer, stream.offset, stream.length),
                None => (
                    get_usize(&view, "buffer").unwrap_or(0),
                    get_usize(&view, "byteOffset").unwrap_or(0),
                    get_usize(&view, "byteLength").unwrap_or(0),
                ),
            };
            let bytes = scene
                .buffers
                .get(buffer)
                .and_then(|b| b.get(offset..offset.checked_add(length)?))
                .ok_or_else(|| {
                    Error::format(
                        &scene.path,
                        format!("bufferViews[{index}]: bytes {offset}..+{length} lie outside buffer {buffer}"),
                    )
                })?;
            Ok((view, bytes, offset, compressed_stream(scene, index)))
        })
        .collect::<Result<_>>()?;
    let mut assembly = Assembly::new(
        output_buffer(
            scene,
            kept.iter().map(|(_, b, _, _)| b.len() + 16).sum::<usize>() + extra,
        )?,
        kept.len(),
        accessors,
    );
    for (mut view, bytes, offset, stream) in kept {
        while assembly.blob.len() % 16 != offset % 16 {
            assembly.blob.push(0);
        }
        let at = assembly.blob.len();
        assembly.blob.extend_from_slice(bytes);
        match stream {
            Some(stream) => keep_compressed(&mut assembly, &mut view, stream, at),
            None => {
                view["buffer"] = 0.into();
                view["byteOffset"] = at.into();
            }
        }
        assembly.views.push(Entry::Kept(view));
    }
    Ok(assembly)
}
