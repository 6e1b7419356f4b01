//! glTF 2.0 in and out. Reading: a strict GLB parser, the `gltf` crate's validation of every
//! reference, buffer uris confined to the input's folder, and bounds-checked accessor reads
//! (sparse included). Writing: the input's JSON kept whole (materials, nodes, skins,
//! animations, extras, extensions), its buffers merged into one, and new accessors for each
//! processed primitive with every attribute and morph target remapped to the split vertices.

use super::files::{write_files, Placement, Target};
use super::{
    folder_of, read_capped, resolve_inside, FileId, Limits, PrimitiveCopy, RawAttribute, Scene,
    ScenePrimitive, Sparse,
};
use crate::error::{Error, Result};
use crate::mesh::Mesh;
use crate::packing::TangentFormat;
use crate::tangents::Tangents;
use base64::Engine as _;
use serde_json::{json, Map, Value};
use std::borrow::Cow;
use std::ops::Range;
use std::path::{Path, PathBuf};

const GLB_MAGIC: &[u8; 4] = b"glTF";
const CHUNK_JSON: u32 = 0x4E4F_534A;
const CHUNK_BIN: u32 = 0x004E_4942;
const FLOAT: u32 = 5126;
const ARRAY_BUFFER: u32 = 34962;
const ELEMENT_ARRAY_BUFFER: u32 = 34963;
/// Required extensions that change how geometry is stored, which tbn cannot read (meshopt's
/// it decodes, `super::meshopt`).
const UNREADABLE_EXTENSIONS: &[&str] = &["KHR_draco_mesh_compression"];

/// Splits a GLB into its JSON and BIN chunks (byte ranges of the file), checking every length
/// against the file.
fn parse_glb(path: &Path, bytes: &[u8]) -> Result<(Range<usize>, Option<Range<usize>>)> {
    let bad = |why: String| Error::format(path, format!("invalid GLB: {why}"));
    let word = |at: usize| -> Option<u32> {
        bytes
            .get(at..at + 4)
            .map(|w| u32::from_le_bytes([w[0], w[1], w[2], w[3]]))
    };
    let (Some(version), Some(length)) = (word(4), word(8)) else {
        return Err(bad(format!(
            "{} bytes is shorter than the 12-byte header",
            bytes.len()
        )));
    };
    if version != 2 {
        return Err(bad(format!("container version {version}, expected 2")));
    }
    if length as usize != bytes.len() {
        return Err(bad(format!(
            "header says {length} bytes, file has {}",
            bytes.len()
        )));
    }
    let mut chunks = Vec::new();
    let mut at = 12usize;
    while at < bytes.len() {
        let (Some(chunk_length), Some(chunk_type)) = (word(at), word(at + 4)) else {
            return Err(bad(format!("truncated chunk header at byte {at}")));
        };
        let start = at + 8;
        let end = start
            .checked_add(chunk_length as usize)
            .filter(|&e| e <= bytes.len())
            .ok_or_else(|| {
                bad(format!(
                    "chunk at byte {at} claims {chunk_length} bytes, past the end"
                ))
            })?;
        chunks.push((chunk_type, start..end));
        at = end;
    }
    match chunks.as_slice() {
        [(CHUNK_JSON, _), rest @ ..] if rest.iter().any(|(t, _)| *t == CHUNK_JSON) => {
            Err(bad("a second JSON chunk".into()))
        }
        [(CHUNK_JSON, json), rest @ ..] => {
            let bin = rest
                .iter()
                .find(|(t, _)| *t == CHUNK_BIN)
                .map(|(_, data)| data.clone());
            Ok((json.clone(), bin))
        }
        _ => Err(bad("the first chunk is not JSON".into())),
    }
}

/// What accessor reads need: the document, its buffers and where errors point.
struct Source<'a> {
    path: &'a Path,
    json: &'a Value,
    buffers: &'a [Vec<u8>],
    limits: &'a Limits,
    /// Bytes of zero-filled accessor data made so far.
    zero_filled: std::cell::Cell<usize>,
}

/// A dense copy of an accessor's elements.
struct AccessorData {
    component_type: u32,
    kind: String,
    normalized: bool,
    count: usize,
    components: usize,
    bytes: Vec<u8>,
    sparse: Option<Sparse>,
}

fn component_size(component_type: u32) -> Option<usize> {
    match component_type {
        5120 | 5121 => Some(1),
        5122 | 5123 => Some(2),
        5125 | 5126 => Some(4),
        _ => None,
    }
}

fn component_count(kind: &str) -> Option<usize> {
    match kind {
        "SCALAR" => Some(1),
        "VEC2" => Some(2),
        "VEC3" => Some(3),
        "VEC4" | "MAT2" => Some(4),
        "MAT3" => Some(9),
        "MAT4" => Some(16),
        _ => None,
    }
}

/// Bytes of one element: matrix columns of 1- and 2-byte components start on 4-byte
/// boundaries (MAT2 of bytes is 8 bytes, MAT3 of bytes 12, MAT3 of shorts 24).
fn element_size(kind: &str, component_size: usize, components: usize) -> usize {
    let columns = match kind {
        "MAT2" => 2,
        "MAT3" => 3,
        "MAT4" => 4,
        _ => return component_size * components,
    };
    columns * (component_size * components / columns).next_multiple_of(4)
}

/// The component at the start of `bytes` as stored (little-endian, not normalized).
fn component_value(component_type: u32, bytes: &[u8]) -> f64 {
    match component_type {
        5120 => bytes[0] as i8 as f64,
        5121 => bytes[0] as f64,
        5122 => i16::from_le_bytes([bytes[0], bytes[1]]) as f64,
        5123 => u16::from_le_bytes([bytes[0], bytes[1]]) as f64,
        5125 => u32::from_le_bytes([bytes[0], bytes[1], bytes[2], bytes[3]]) as f64,
        _ => f32::from_le_bytes([bytes[0], bytes[1], bytes[2], bytes[3]]) as f64,
    }
}

/// Zero-filled data an input may ask for beyond its own buffers (accessors with no bufferView).
const ZERO_FILLED_SLACK: usize = 64 << 20;

/// `bytes` zeroed bytes, or an out-of-memory error naming `what` if the system refuses them.
fn zeroed(bytes: usize, path: &Path, what: &str) -> Result<Vec<u8>> {
    crate::memory::ensure_memory(bytes, &format!("{}: {what}", path.display()))?;
    let mut data = Vec::new();
    data.try_reserve_exact(bytes).map_err(|_| {
        Error::OutOfMemory(format!(
            "{}: {what} needs {} MiB, which the system refused",
            path.display(),
            bytes.div_ceil(1 << 20)
        ))
    })?;
    data.resize(bytes, 0);
    Ok(data)
}

fn get_usize(object: &Value, key: &str) -> Option<usize> {
    object.get(key).and_then(Value::as_u64).map(|v| v as usize)
}

impl Source<'_> {
    fn error(&self, message: String) -> Error {
        Error::format(self.path, message)
    }

    /// The bytes of bufferView `index` (checked against its buffer).
    fn view_bytes(&self, index: usize, what: &str) -> Result<(&[u8], Option<usize>)> {
        let view = self.json["bufferViews"]
            .get(index)
            .ok_or_else(|| self.error(format!("{what}: bufferView {index} does not exist")))?;
        let buffer = get_usize(view, "buffer").unwrap_or(usize::MAX);
        let data = self.buffers.get(buffer).ok_or_else(|| {
            self.error(format!(
                "bufferViews[{index}]: buffer {buffer} does not exist"
            ))
        })?;
        let offset = get_usize(view, "byteOffset").unwrap_or(0);
        let length = get_usize(view, "byteLength").unwrap_or(0);
        let bytes = offset
            .checked_add(length)
            .and_then(|end| data.get(offset..end))
            .ok_or_else(|| {
                self.error(format!(
                    "bufferViews[{index}]: bytes {offset}..+{length} run past buffer {buffer} ({} bytes)",
                    data.len()
                ))
            })?;
        Ok((bytes, get_usize(view, "byteStride")))
    }

    /// Reads accessor `index` (named by `what` in errors) into a dense array, sparse included.
    fn accessor(&self, index: usize, what: &str) -> Result<AccessorData> {
        let here = format!("{what} (accessor {index})");
        let accessor = self.json["accessors"]
            .get(index)
            .ok_or_else(|| self.error(format!("{what}: accessor {index} does not exist")))?;
        let component_type = get_usize(accessor, "componentType").unwrap_or(0) as u32;
        let kind = accessor["type"].as_str().unwrap_or("").to_string();
        let (Some(size), Some(components)) =
            (component_size(component_type), component_count(&kind))
        else {
            return Err(self.error(format!(
                "{here}: unknown type {kind} / componentType {component_type}"
            )));
        };
        let count = get_usize(accessor, "count").unwrap_or(0);
        if count == 0 {
            return Err(self.error(format!("{here}: count is 0")));
        }
        if count > self.limits.max_elements {
            return Err(self.error(format!(
                "{here}: count {count} exceeds the limit of {} (raise it with --max-elements)",
                self.limits.max_elements
            )));
        }
        let element = element_size(&kind, size, components);
        let total = count.checked_mul(element).ok_or_else(|| {
            self.error(format!(
                "{here}: {count} elements of {element} bytes overflow"
            ))
        })?;
        let view_index = get_usize(accessor, "bufferView");
        if view_index.is_none() {
            // All zeros (sparse may fill some): data from nothing, so no more of it than the
            // file's own buffers hold, plus room for sparse morph targets.
            let real: usize = self.buffers.iter().map(Vec::len).sum();
            let allowed = real.saturating_add(ZERO_FILLED_SLACK);
            let zero_filled = self.zero_filled.get().saturating_add(total);
            if zero_filled > allowed {
                return Err(self.error(format!(
                    "{here}: {count} elements with no bufferView would make {} MiB of zeros, \
                     more than the file's {} MiB of data allow",
                    zero_filled.div_ceil(1 << 20),
                    real.div_ceil(1 << 20)
                )));
            }
            self.zero_filled.set(zero_filled);
        }
        let mut bytes = Vec::new();
        if let Some(view_index) = view_index {
            let (view, stride) = self.view_bytes(view_index, &here)?;
            let stride = stride.unwrap_or(element);
            if stride < element {
                return Err(self.error(format!(
                    "{here}: byteStride {stride} is smaller than an element ({element})"
                )));
            }
            let offset = get_usize(accessor, "byteOffset").unwrap_or(0);
            offset
                .checked_add(element)
                .and_then(|first| (count - 1).checked_mul(stride)?.checked_add(first))
                .filter(|&n| n <= view.len())
                .ok_or_else(|| {
                    self.error(format!(
                        "{here}: {count} elements run past its bufferView ({} bytes)",
                        view.len()
                    ))
                })?;
            bytes = zeroed(total, self.path, &here)?;
            if stride == element {
                bytes.copy_from_slice(&view[offset..offset + count * element]);
            } else {
                for (i, out) in bytes.chunks_exact_mut(element).enumerate() {
                    let at = offset + i * stride;
                    out.copy_from_slice(&view[at..at + element]);
                }
            }
        }
        if view_index.is_none() {
            bytes = zeroed(total, self.path, &here)?;
        }
        let sparse = match accessor.get("sparse") {
            Some(sparse) => {
                let base = view_index.is_some().then(|| bytes.clone());
                let indices = self.apply_sparse(sparse, &here, count, element, &mut bytes)?;
                Some(Sparse { indices, base })
            }
            // All zeros: written again with no data.
            None if view_index.is_none() => Some(Sparse {
                indices: Vec::new(),
                base: None,
            }),
            None => None,
        };
        Ok(AccessorData {
            sparse,
            component_type,
            kind,
            normalized: accessor["normalized"].as_bool().unwrap_or(false),
            count,
            components,
            bytes,
        })
    }

    fn apply_sparse(
        &self,
        sparse: &Value,
        here: &str,
        count: usize,
        element: usize,
        bytes: &mut [u8],
    ) -> Result<Vec<u32>> {
        let sparse_count = get_usize(sparse, "count").unwrap_or(0);
        let index_type = get_usize(&sparse["indices"], "componentType").unwrap_or(0) as u32;
        let index_size = match index_type {
            5121 | 5123 | 5125 => component_size(index_type).unwrap_or(4),
            _ => {
                return Err(self.error(format!(
                    "{here}: sparse indices have componentType {index_type}"
                )))
            }
        };
        let slice = |part: &Value, width: usize| -> Result<Vec<u8>> {
            let view = get_usize(part, "bufferView").unwrap_or(usize::MAX);
            let (data, _) = self.view_bytes(view, here)?;
            let offset = get_usize(part, "byteOffset").unwrap_or(0);
            sparse_count
                .checked_mul(width)
                .and_then(|n| n.checked_add(offset))
                .and_then(|end| data.get(offset..end))
                .map(<[u8]>::to_vec)
                .ok_or_else(|| self.error(format!("{here}: sparse data runs past its bufferView")))
        };
        let indices = slice(&sparse["indices"], index_size)?;
        let values = slice(&sparse["values"], element)?;
        let mut targets = Vec::with_capacity(sparse_count);
        for (k, raw) in indices.chunks_exact(index_size).enumerate() {
            let target = raw
                .iter()
                .rev()
                .fold(0usize, |acc, &b| (acc << 8) | b as usize);
            if target >= count {
                return Err(self.error(format!("{here}: sparse index {target} >= count {count}")));
            }
            targets.push(target as u32);
            bytes[target * element..(target + 1) * element]
                .copy_from_slice(&values[k * element..(k + 1) * element]);
        }
        // The specification asks for increasing indices; the last value set wins either way.
        targets.sort_unstable();
        targets.dedup();
        Ok(targets)
    }

    fn raw_attribute(&self, semantic: &str, index: usize, what: &str) -> Result<RawAttribute> {
        let data = self.accessor(index, what)?;
        if data.component_type == FLOAT {
            let float = |b: &[u8]| f32::from_le_bytes([b[0], b[1], b[2], b[3]]);
            if let Some((position, value)) = data
                .bytes
                .chunks_exact(4)
                .map(float)
                .enumerate()
                .find(|(_, v)| !v.is_finite())
            {
                return Err(self.error(format!(
                    "{what} (accessor {index}): element {} is not finite ({value})",
                    position / data.components,
                )));
            }
        }
        Ok(RawAttribute {
            semantic: semantic.to_string(),
            component_type: data.component_type,
            element_size: data.bytes.len() / data.count,
            kind: data.kind,
            normalized: data.normalized,
            data: data.bytes,
            sparse: data.sparse,
        })
    }
}

/// Whether the document uses KHR_mesh_quantization (which allows more attribute types).
pub(super) fn uses_quantization(json: &Value) -> bool {
    json["extensionsUsed"]
        .as_array()
        .is_some_and(|used| used.iter().any(|e| e == "KHR_mesh_quantization"))
}

/// A `TEXCOORD_n` attribute as the math reads it: floats (normalised integers scaled), v-up.
pub(super) fn texture_coordinates(
    attribute: &RawAttribute,
    what: &str,
    path: &Path,
    quantized: bool,
) -> Result<Vec<[f32; 2]>> {
    Ok(super::flip_v(&to_vectors(
        attribute, what, path, quantized,
    )?))
}

/// Float vectors from a raw attribute: floats as they are, normalised integers scaled to [0, 1].
/// The attribute's elements as float vectors. Without KHR_mesh_quantization (`quantized`) only
/// the core types (float, normalized unsigned bytes and shorts) are read.
pub(super) fn to_vectors<const N: usize>(
    attribute: &RawAttribute,
    what: &str,
    path: &Path,
    quantized: bool,
) -> Result<Vec<[f32; N]>> {
    let components = component_count(&attribute.kind).unwrap_or(0);
    let size = component_size(attribute.component_type).unwrap_or(0);
    let core = attribute.component_type == FLOAT
        || (attribute.normalized && matches!(attribute.component_type, 5121 | 5123));
    let decode: fn(&[u8]) -> f32 = match (attribute.component_type, attribute.normalized) {
        _ if !core && !quantized => {
            return Err(Error::format(
                path,
                format!(
                    "{what}: componentType {} is not allowed here (without KHR_mesh_quantization)",
                    attribute.component_type
                ),
            ))
        }
        (FLOAT, _) => |b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]),
        // The glTF specification's normalisation of integer components.
        (5120, true) => |b| (b[0] as i8 as f32 / 127.0).max(-1.0),
        (5121, true) => |b| b[0] as f32 / 255.0,
        (5122, true) => |b| (i16::from_le_bytes([b[0], b[1]]) as f32 / 32767.0).max(-1.0),
        (5123, true) => |b| u16::from_le_bytes([b[0], b[1]]) as f32 / 65535.0,
        (5120, false) => |b| b[0] as i8 as f32,
        (5121, false) => |b| b[0] as f32,
        (5122, false) => |b| i16::from_le_bytes([b[0], b[1]]) as f32,
        (5123, false) => |b| u16::from_le_bytes([b[0], b[1]]) as f32,
        _ => {
            return Err(Error::format(
                path,
                format!(
                    "{what}: componentType {} is not allowed here",
                    attribute.component_type
                ),
            ))
        }
    };
    if components != N {
        return Err(Error::format(
            path,
            format!("{what}: type {} where VEC{N} is required", attribute.kind),
        ));
    }
    if attribute.component_type == FLOAT && cfg!(target_endian = "little") {
        // Tightly packed little-endian floats: the bytes are the vectors.
        return Ok(bytemuck::pod_collect_to_vec(&attribute.data));
    }
    Ok(attribute
        .data
        .chunks_exact(attribute.element_size)
        .map(|e| std::array::from_fn(|k| decode(&e[k * size..])))
        .collect())
}

/// Triangle-list indices for a primitive of `mode` over `count` vertices.
fn triangle_indices(mode: u64, list: Vec<u32>) -> Vec<u32> {
    match mode {
        5 => (0..list.len().saturating_sub(2))
            .flat_map(|i| {
                if i % 2 == 0 {
                    [list[i], list[i + 1], list[i + 2]]
                } else {
                    [list[i + 1], list[i], list[i + 2]]
                }
            })
            .collect(),
        6 => (1..list.len().saturating_sub(1))
            .flat_map(|i| [list[i], list[i + 1], list[0]])
            .collect(),
        _ => list,
    }
}

/// Loads a glTF or GLB file's contents; owned contents give their BIN chunk to the scene
/// without a copy.
pub(super) fn load(path: &Path, bytes: Cow<'_, [u8]>, limits: &Limits) -> Result<Scene> {
    let (json_range, bin_range) = if bytes.starts_with(GLB_MAGIC) {
        parse_glb(path, &bytes)?
    } else {
        (0..bytes.len(), None)
    };
    let json_bytes = &bytes[json_range];
    if json_bytes.len() as u64 > limits.max_json_bytes {
        return Err(Error::format(
            path,
            format!(
                "the glTF JSON is {} bytes, over the limit of {} (raise it with --max-json-bytes)",
                json_bytes.len(),
                limits.max_json_bytes
            ),
        ));
    }
    // Common writers put a UTF-8 byte order mark before the JSON and pad a GLB's JSON chunk
    // with NULs (the specification says spaces).
    let json_bytes = json_bytes
        .strip_prefix(b"\xEF\xBB\xBF")
        .unwrap_or(json_bytes);
    let end = json_bytes
        .iter()
        .rposition(|&b| !(b == 0 || b.is_ascii_whitespace()))
        .map_or(0, |last| last + 1);
    let json: Value = serde_json::from_slice(&json_bytes[..end])
        .map_err(|e| Error::format(path, format!("invalid glTF JSON: {e}")))?;
    check_extensions(path, &json)?;
    // gltf-json's strict checks on everything but the animations, whose channels extensions
    // relax (KHR_animation_pointer's have no node): those get tbn's own reference checks, and
    // are carried through as they are.
    let strict: Map<String, Value> = json
        .as_object()
        .into_iter()
        .flatten()
        .filter(|(key, _)| !RELAXED_PROPERTIES.contains(&key.as_str()))
        .map(|(key, value)| (key.clone(), value.clone()))
        .collect();
    check_animation_references(path, &json)?;
    let root = <gltf::json::Root as serde::Deserialize>::deserialize(&Value::Object(strict))
        .map_err(|e| Error::format(path, format!("invalid glTF: {e}")))?;
    check_primitive_references(path, &json)?;
    validate(path, &root)?;
    drop(root);
    let version = json["asset"]["version"].as_str().unwrap_or("");
    if !version.starts_with("2.") {
        return Err(Error::format(
            path,
            format!("asset.version is '{version}', tbn reads glTF 2.x"),
        ));
    }
    let bin = bin_range.map(|range| match bytes {
        Cow::Owned(mut file) => {
            file.truncate(range.end);
            file.drain(..range.start);
            file
        }
        Cow::Borrowed(file) => file[range].to_vec(),
    });
    let mut reads = image_files(path, &json);
    let mut buffers = load_buffers(path, &json, bin, limits, &mut reads)?;
    let mut json = json;
    let decoded = super::meshopt::decompress(path, &mut json, &mut buffers, limits.max_file_bytes)?;
    let source = Source {
        path,
        json: &json,
        buffers: &buffers,
        limits,
        zero_filled: Default::default(),
    };
    let mut primitives = Vec::new();
    let mut copies = Vec::new();
    let mut shared_geometry = std::collections::HashMap::new();
    let mut warnings = Vec::new();
    if !decoded.is_empty() {
        warnings.push(format!(
            "{}: {} decoded; the output is written uncompressed",
            path.display(),
            decoded.join(" and ")
        ));
    }
    for (mesh_index, mesh) in json["meshes"].as_array().into_iter().flatten().enumerate() {
        for (primitive_index, primitive) in mesh["primitives"]
            .as_array()
            .into_iter()
            .flatten()
            .enumerate()
        {
            // `label` goes into messages that already start with the path.
            let label = match mesh["name"].as_str() {
                Some(name) => format!(
                    "mesh {mesh_index} '{}' primitive {primitive_index}",
                    super::name_for_message(name)
                ),
                None => format!("mesh {mesh_index} primitive {primitive_index}"),
            };
            let mode = primitive["mode"].as_u64().unwrap_or(4);
            if mode < 4 {
                continue; // points and lines pass through untouched
            }
            // A primitive reading the same accessors as an earlier one (and the same UV set)
            // shares its results instead of being loaded, computed and written again.
            let (uv_set, _) = tangent_uv_set(&json, primitive);
            let key = serde_json::to_string(&[
                &primitive["attributes"],
                &primitive["indices"],
                &primitive["mode"],
                &primitive["targets"],
                &uv_set.into(),
            ])
            .unwrap_or_default();
            if let Some(&of) = shared_geometry.get(&key) {
                copies.push(PrimitiveCopy {
                    mesh_index,
                    primitive_index,
                    of,
                });
                continue;
            }
            shared_geometry.insert(key, primitives.len());
            let loaded = load_primitive(&source, primitive, &label, mode)?;
            let (uv_set, normal_mapped) = tangent_uv_set(&json, primitive);
            primitives.push(ScenePrimitive {
                has_tangents: primitive["attributes"].get("TANGENT").is_some(),
                uv_source: (!loaded.missing_uvs).then(|| format!("TEXCOORD_{uv_set}")),
                normal_mapped,
                compute: true,
                label: format!("{}: {label}", path.display()),
                mesh_index,
                primitive_index,
                mesh: loaded.mesh,
                normals_generated: loaded.normals_generated,
                attributes: loaded.attributes,
                targets: loaded.targets,
                tangents: loaded.tangents,
            });
        }
    }
    if primitives.is_empty() {
        return Err(Error::format(path, "the file has no triangle primitives"));
    }
    Ok(Scene {
        path: path.to_path_buf(),
        json,
        buffers,
        primitives,
        copies,
        warnings,
        reads,
    })
}

/// The files the document's images name (those that resolve inside the input's folder), which
/// the writer reads to embed them.
fn image_files(path: &Path, json: &Value) -> Vec<FileId> {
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

/// Refuses, before anything else is read, what tbn cannot carry through faithfully: a required
/// extension it does not know (a loader must refuse those), and compressed geometry (decoding
/// it is not supported yet; keeping it beside re-split attributes would leave stale data).
fn check_extensions(path: &Path, json: &Value) -> Result<()> {
    let name = |e: &Value| super::name_for_message(e.as_str().unwrap_or("?"));
    for extension in json["extensionsRequired"].as_array().into_iter().flatten() {
        let text = extension.as_str().unwrap_or("");
        if UNREADABLE_EXTENSIONS.contains(&text) {
            return Err(Error::format(
                path,
                format!("extensionsRequired names {text}, which tbn cannot decode (decompress the file first)"),
            ));
        }
        if super::meshopt::NAMES.contains(&text) {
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
fn check_primitive_references(path: &Path, json: &Value) -> Result<()> {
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
const RELAXED_PROPERTIES: [&str; 1] = ["animations"];

/// The references of every animation (samplers to accessors, channels to samplers and, when
/// they name one, to a node), which tbn renumbers and must therefore be able to follow.
fn check_animation_references(path: &Path, json: &Value) -> Result<()> {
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

/// The `gltf` crate's reference and enum checks; unknown required extensions are left to tbn's
/// own check (it passes them through).
fn validate(path: &Path, root: &gltf::json::Root) -> Result<()> {
    use gltf::json::validation::{Error as ValidationError, Validate};
    let mut first: Option<String> = None;
    // gltf-json's validation itself panics on some dangling references (a POSITION naming a
    // missing accessor); such a panic is reported as the invalid reference it is.
    super::guarded(|| {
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
            if !zero_filled {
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

fn load_buffers(
    path: &Path,
    json: &Value,
    mut bin: Option<Vec<u8>>,
    limits: &Limits,
    reads: &mut Vec<FileId>,
) -> Result<Vec<Vec<u8>>> {
    let folder = folder_of(path);
    let mut buffers = Vec::new();
    for (index, buffer) in json["buffers"].as_array().into_iter().flatten().enumerate() {
        let declared = get_usize(buffer, "byteLength").unwrap_or(0);
        let what = format!("buffers[{index}]");
        let mut data = match buffer["uri"].as_str() {
            // meshopt's fallback buffer: the compressed views decode into buffers of their own.
            None if super::meshopt::is_fallback(buffer) && !(index == 0 && bin.is_some()) => {
                buffers.push(Vec::new());
                continue;
            }
            None => match (index, if index == 0 { bin.take() } else { None }) {
                (0, Some(bin)) => bin,
                _ => {
                    return Err(Error::format(
                        path,
                        format!("{what} has no uri and there is no GLB BIN chunk for it"),
                    ))
                }
            },
            Some(uri) if uri.starts_with("data:") => decode_data_uri(uri).ok_or_else(|| {
                Error::format(
                    path,
                    format!("{what}: malformed data: uri (only base64 is supported)"),
                )
            })?,
            Some(uri) => {
                let decoded = percent_decode(uri).ok_or_else(|| {
                    Error::format(
                        path,
                        format!(
                            "{what}: uri '{}' is not valid percent-encoded UTF-8",
                            super::name_for_message(uri)
                        ),
                    )
                })?;
                let file = resolve_inside(&folder, &decoded, path, &what)?;
                let (bytes, id) = read_capped(&file, limits.max_file_bytes)?;
                reads.push(id);
                bytes
            }
        };
        if data.len() < declared {
            return Err(Error::format(
                path,
                format!(
                    "{what}: byteLength is {declared} but the data has {} bytes",
                    data.len()
                ),
            ));
        }
        data.truncate(declared);
        buffers.push(data);
    }
    Ok(buffers)
}

fn decode_data_uri(uri: &str) -> Option<Vec<u8>> {
    let (header, payload) = uri.split_once(',')?;
    if !header.ends_with(";base64") {
        return None;
    }
    base64::engine::general_purpose::STANDARD
        .decode(payload)
        .ok()
}

fn percent_decode(uri: &str) -> Option<String> {
    let bytes = uri.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i] == b'%' {
            let hex = std::str::from_utf8(bytes.get(i + 1..i + 3)?).ok()?;
            out.push(u8::from_str_radix(hex, 16).ok()?);
            i += 3;
        } else {
            out.push(bytes[i]);
            i += 1;
        }
    }
    String::from_utf8(out).ok()
}

/// The UV set a primitive's tangents follow, and whether its material has a normal texture:
/// the normal texture's `texCoord`, else the clearcoat normal texture's
/// (KHR_materials_clearcoat), else 0.
fn tangent_uv_set(json: &Value, primitive: &Value) -> (u64, bool) {
    let material = primitive["material"]
        .as_u64()
        .and_then(|m| json["materials"].get(m as usize));
    let textures = material.map(|m| {
        [
            &m["normalTexture"],
            &m["extensions"]["KHR_materials_clearcoat"]["clearcoatNormalTexture"],
        ]
    });
    let normal_texture = textures
        .into_iter()
        .flatten()
        .find(|texture| texture.is_object());
    (
        normal_texture
            .and_then(|t| t["texCoord"].as_u64())
            .unwrap_or(0),
        normal_texture.is_some(),
    )
}

struct LoadedPrimitive {
    mesh: Mesh,
    tangents: Option<Vec<[f32; 4]>>,
    normals_generated: bool,
    missing_uvs: bool,
    attributes: Vec<RawAttribute>,
    targets: Vec<Vec<RawAttribute>>,
}

fn load_primitive(
    source: &Source,
    primitive: &Value,
    label: &str,
    mode: u64,
) -> Result<LoadedPrimitive> {
    let path = source.path;
    if mode > 6 {
        return Err(Error::format(path, format!("{label}: unknown mode {mode}")));
    }
    let Some(attribute_map) = primitive["attributes"].as_object() else {
        return Err(Error::format(path, format!("{label}: no attributes")));
    };
    let read_all = |map: &Map<String, Value>, prefix: &str| -> Result<Vec<RawAttribute>> {
        map.iter()
            .map(|(semantic, index)| {
                let index = index.as_u64().map(|i| i as usize).unwrap_or(usize::MAX);
                source.raw_attribute(semantic, index, &format!("{label} {prefix}{semantic}"))
            })
            .collect()
    };
    let mut attributes = read_all(attribute_map, "")?;
    // The file's own tangents, float or (KHR_mesh_quantization) normalized integers.
    let tangents = attributes
        .iter()
        .find(|a| {
            a.semantic == "TANGENT"
                && a.kind == "VEC4"
                && (a.component_type == FLOAT
                    || (a.normalized && matches!(a.component_type, 5120 | 5122)))
        })
        .and_then(|a| to_vectors::<4>(a, "TANGENT", source.path, true).ok());
    attributes.retain(|a| a.semantic != "TANGENT");
    let position = attributes
        .iter()
        .find(|a| a.semantic == "POSITION")
        .ok_or_else(|| Error::format(path, format!("{label}: no POSITION attribute")))?;
    let vertex_count = position.count();
    let mut targets = Vec::new();
    for (t, target) in primitive["targets"]
        .as_array()
        .into_iter()
        .flatten()
        .enumerate()
    {
        let map = target.as_object().ok_or_else(|| {
            Error::format(path, format!("{label}: targets[{t}] is not an object"))
        })?;
        targets.push(read_all(map, &format!("targets[{t}]."))?);
    }
    for attribute in attributes.iter().chain(targets.iter().flatten()) {
        if attribute.count() != vertex_count {
            return Err(Error::InvalidMesh {
                context: format!("{}: {label}", path.display()),
                problem: crate::MeshProblem::CountMismatch {
                    attribute: attribute.semantic.clone(),
                    expected: vertex_count,
                    found: attribute.count(),
                },
            });
        }
    }
    let list: Vec<u32> = match primitive["indices"].as_u64() {
        Some(index) => {
            let what = format!("{label} indices");
            let data = source.accessor(index as usize, &what)?;
            if data.kind != "SCALAR" {
                return Err(Error::format(
                    path,
                    format!("{what}: type {} where SCALAR is required", data.kind),
                ));
            }
            match data.component_type {
                5121 => data.bytes.iter().map(|&b| b as u32).collect(),
                5123 => bytemuck::pod_collect_to_vec::<u8, u16>(&data.bytes)
                    .into_iter()
                    .map(u32::from)
                    .collect(),
                5125 => bytemuck::pod_collect_to_vec(&data.bytes),
                other => {
                    return Err(Error::format(
                        path,
                        format!("{what}: componentType {other} is not an index type"),
                    ))
                }
            }
        }
        None => (0..vertex_count as u32).collect(),
    };
    if mode == 4 && list.len() % 3 != 0 {
        return Err(Error::InvalidMesh {
            context: format!("{}: {label}", path.display()),
            problem: crate::MeshProblem::IndexCountNotMultipleOf3(list.len()),
        });
    }
    if mode != 4 {
        // A strip or fan of n indices becomes 3 (n - 2) of them.
        let listed = list.len().saturating_sub(2).saturating_mul(3);
        if listed > source.limits.max_elements {
            return Err(Error::InvalidMesh {
                context: format!("{}: {label}", path.display()),
                problem: crate::MeshProblem::TooLarge {
                    count: listed,
                    limit: source.limits.max_elements,
                },
            });
        }
        crate::memory::ensure_memory(
            listed.saturating_mul(4),
            &format!("{}: {label}: the strip or fan as triangles", path.display()),
        )?;
    }
    let indices = triangle_indices(mode, list);

    let (uv_set, _) = tangent_uv_set(source.json, primitive);
    let uv_name = format!("TEXCOORD_{uv_set}");
    let quantized = uses_quantization(source.json);
    let uv_attribute = attributes.iter().find(|a| a.semantic == uv_name);
    let missing_uvs = uv_attribute.is_none();
    let mesh = Mesh {
        positions: to_vectors(position, &format!("{label} POSITION"), path, quantized)?,
        uvs: match uv_attribute {
            Some(a) => texture_coordinates(a, &format!("{label} {uv_name}"), path, quantized)?,
            None => vec![[0.0, 0.0]; vertex_count],
        },
        normals: attributes
            .iter()
            .find(|a| a.semantic == "NORMAL")
            .map(|a| to_vectors(a, &format!("{label} NORMAL"), path, quantized))
            .transpose()?,
        indices,
    };
    mesh.validate().map_err(|problem| Error::InvalidMesh {
        context: format!("{}: {label}", path.display()),
        problem,
    })?;
    if tangents
        .as_ref()
        .is_some_and(|t| t.len() != mesh.vertex_count())
    {
        return Err(Error::InvalidMesh {
            context: format!("{}: {label}", path.display()),
            problem: crate::MeshProblem::CountMismatch {
                attribute: "TANGENT".into(),
                expected: mesh.vertex_count(),
                found: tangents.as_ref().map_or(0, Vec::len),
            },
        });
    }
    let loaded = LoadedPrimitive {
        normals_generated: mesh.normals.is_none(),
        tangents,
        mesh,
        missing_uvs,
        attributes,
        targets,
    };
    Ok(if loaded.normals_generated {
        with_flat_normals(loaded)
    } else {
        loaded
    })
}

/// The glTF rule for a primitive without normals: flat normals, so every corner becomes its
/// own vertex (all attributes and targets follow).
fn with_flat_normals(loaded: LoadedPrimitive) -> LoadedPrimitive {
    let corners = &loaded.mesh.indices;
    let gather = |a: &RawAttribute| a.gathered(corners);
    let normals: Vec<[f32; 3]> = corners
        .chunks_exact(3)
        .flat_map(|tri| {
            let p = [0, 1, 2].map(|k| glam::Vec3::from(loaded.mesh.positions[tri[k] as usize]));
            let n = (p[1] - p[0])
                .cross(p[2] - p[0])
                .try_normalize()
                .unwrap_or(glam::Vec3::Z);
            [n.to_array(); 3]
        })
        .collect();
    let mut attributes: Vec<RawAttribute> = loaded.attributes.iter().map(gather).collect();
    attributes.push(RawAttribute::from_floats("NORMAL", &normals));
    let mesh = Mesh {
        positions: corners
            .iter()
            .map(|&v| loaded.mesh.positions[v as usize])
            .collect(),
        uvs: corners
            .iter()
            .map(|&v| loaded.mesh.uvs[v as usize])
            .collect(),
        normals: Some(normals),
        indices: (0..corners.len() as u32).collect(),
    };
    let tangents = loaded
        .tangents
        .as_ref()
        .map(|t| corners.iter().map(|&v| t[v as usize]).collect());
    LoadedPrimitive {
        mesh,
        tangents,
        attributes,
        targets: loaded
            .targets
            .iter()
            .map(|target| target.iter().map(gather).collect())
            .collect(),
        ..loaded
    }
}

/// The output buffer being assembled: one binary blob, with its bufferViews and accessors.
struct Assembly {
    blob: Vec<u8>,
    views: Vec<Entry<NewView>>,
    accessors: Vec<Entry<NewAccessor>>,
}

/// An accessor or bufferView of the output: one kept from the input as it was, or a new one,
/// typed (a JSON tree of each took about 1 KB; documents of many primitives have millions).
#[derive(serde::Serialize)]
#[serde(untagged)]
enum Entry<T> {
    Kept(Value),
    New(T),
}

#[derive(serde::Serialize)]
#[serde(rename_all = "camelCase")]
struct NewView {
    buffer: u32,
    byte_offset: usize,
    byte_length: usize,
    #[serde(skip_serializing_if = "Option::is_none")]
    byte_stride: Option<usize>,
    #[serde(skip_serializing_if = "Option::is_none")]
    target: Option<u32>,
}

#[derive(serde::Serialize)]
#[serde(rename_all = "camelCase")]
struct NewAccessor {
    #[serde(skip_serializing_if = "Option::is_none")]
    buffer_view: Option<usize>,
    component_type: u32,
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    normalized: bool,
    count: usize,
    #[serde(rename = "type")]
    kind: &'static str,
    #[serde(skip_serializing_if = "Option::is_none")]
    min: Option<Value>,
    #[serde(skip_serializing_if = "Option::is_none")]
    max: Option<Value>,
    #[serde(skip_serializing_if = "Option::is_none")]
    sparse: Option<Value>,
}

impl NewAccessor {
    fn new(buffer_view: usize, component_type: u32, count: usize, kind: &str) -> Self {
        NewAccessor {
            buffer_view: Some(buffer_view),
            sparse: None,
            component_type,
            normalized: false,
            count,
            kind: static_kind(kind),
            min: None,
            max: None,
        }
    }
}

/// The accessor type names as static strings (every new accessor has one).
fn static_kind(kind: &str) -> &'static str {
    ["SCALAR", "VEC2", "VEC3", "VEC4", "MAT2", "MAT3", "MAT4"]
        .into_iter()
        .find(|k| *k == kind)
        .unwrap_or("SCALAR")
}

/// The output document: the input's, with the accessors and bufferViews of the assembly.
#[derive(serde::Serialize)]
struct Document<'a> {
    #[serde(flatten)]
    rest: &'a Map<String, Value>,
    accessors: &'a [Entry<NewAccessor>],
    #[serde(rename = "bufferViews")]
    views: &'a [Entry<NewView>],
}

impl Assembly {
    fn push_view(&mut self, bytes: &[u8], target: Option<u32>, stride: Option<usize>) -> usize {
        self.push_view_with(bytes.len(), target, stride, |view| {
            view.copy_from_slice(bytes)
        })
    }

    /// Appends a bufferView of `length` bytes (4-aligned) that `fill` writes in place.
    fn push_view_with(
        &mut self,
        length: usize,
        target: Option<u32>,
        stride: Option<usize>,
        fill: impl FnOnce(&mut [u8]),
    ) -> usize {
        let start = self.blob.len().next_multiple_of(4);
        self.blob.resize(start + length, 0);
        fill(&mut self.blob[start..]);
        self.views.push(Entry::New(NewView {
            buffer: 0,
            byte_offset: start,
            byte_length: length,
            byte_stride: stride,
            target,
        }));
        self.views.len() - 1
    }

    /// A vertex attribute accessor: `attribute`'s elements for `source`, each element padded to
    /// 4 bytes as glTF requires of vertex data. POSITION gets its min and max. A sparse
    /// attribute stays sparse: its base (zeros, or the base's elements for `source`) and a
    /// sparse section setting every element copied from a set one.
    fn push_attribute(&mut self, attribute: &RawAttribute, source: &[u32]) -> usize {
        let size = attribute.element_size;
        let element = |v: usize| {
            let start = source[v] as usize * size;
            &attribute.data[start..start + size]
        };
        let stride = size.next_multiple_of(4);
        // Matrices always say their stride: their columns carry padding.
        let stated_stride = (stride != size || attribute.kind.starts_with("MAT")).then_some(stride);
        let sparse = attribute
            .sparse
            .as_ref()
            .map(|s| s.gathered(source, size, attribute.count()));
        let view = match &sparse {
            None => Some(self.push_view_with(
                source.len() * stride,
                Some(ARRAY_BUFFER),
                stated_stride,
                |out| attribute.gather_into(source, stride, out),
            )),
            Some(Sparse {
                base: Some(base), ..
            }) => Some(self.push_view_with(
                source.len() * stride,
                Some(ARRAY_BUFFER),
                stated_stride,
                |out| {
                    for (slot, item) in out.chunks_exact_mut(stride).zip(base.chunks_exact(size)) {
                        slot[..size].copy_from_slice(item);
                    }
                },
            )),
            Some(Sparse { base: None, .. }) => None,
        };
        let mut accessor =
            NewAccessor::new(0, attribute.component_type, source.len(), &attribute.kind);
        accessor.buffer_view = view;
        accessor.normalized = attribute.normalized;
        if let Some(sparse) = sparse.filter(|s| !s.indices.is_empty()) {
            let (index_type, index_bytes): (u32, Vec<u8>) = if source.len() <= 1 << 16 {
                let short: Vec<u16> = sparse.indices.iter().map(|&i| i as u16).collect();
                (5123, bytemuck::cast_slice(&short).to_vec())
            } else {
                (5125, bytemuck::cast_slice(&sparse.indices).to_vec())
            };
            let indices_view = self.push_view(&index_bytes, None, None);
            let values_view = self.push_view_with(sparse.indices.len() * size, None, None, |out| {
                for (slot, &v) in out.chunks_exact_mut(size).zip(&sparse.indices) {
                    slot.copy_from_slice(element(v as usize));
                }
            });
            accessor.sparse = Some(json!({
                "count": sparse.indices.len(),
                "indices": { "bufferView": indices_view, "componentType": index_type },
                "values": { "bufferView": values_view },
            }));
        }
        // The specification requires POSITION's bounds, in the stored (not normalized) values,
        // whatever its component type (KHR_mesh_quantization stores integers).
        if attribute.semantic == "POSITION" && attribute.kind == "VEC3" {
            if let Some(component) = component_size(attribute.component_type) {
                let (mut min, mut max) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
                for v in 0..source.len() {
                    let item = element(v);
                    for k in 0..3 {
                        let value =
                            component_value(attribute.component_type, &item[component * k..]);
                        min[k] = min[k].min(value);
                        max[k] = max[k].max(value);
                    }
                }
                let bound = |values: [f64; 3]| -> Value {
                    if attribute.component_type == FLOAT {
                        json!(values.map(|v| v as f32))
                    } else {
                        json!(values.map(|v| v as i64))
                    }
                };
                accessor.min = Some(bound(min));
                accessor.max = Some(bound(max));
            }
        }
        self.accessors.push(Entry::New(accessor));
        self.accessors.len() - 1
    }
}

/// Writes `scene` with `results` (one per primitive) to `output` as `.glb` or `.gltf` (+ `.bin`
/// beside it), atomically. Returns warnings (images that could not be embedded).
/// `format` is how the TANGENTs are stored (with KHR_mesh_quantization for the integer ones).
pub fn write_gltf(
    scene: &Scene,
    results: &[Tangents],
    output: &Path,
    format: TangentFormat,
) -> Result<Vec<String>> {
    assert_eq!(
        scene.primitives.len(),
        results.len(),
        "one result per primitive"
    );
    write(scene, scene.json.clone(), results, Some(format), output)
}

/// [`write_gltf`] that consumes the scene, so its glTF document is changed in place instead of
/// copied (for documents of many primitives that copy is most of the memory).
pub fn write_gltf_consuming(
    mut scene: Scene,
    results: &[Tangents],
    output: &Path,
    format: TangentFormat,
) -> Result<Vec<String>> {
    assert_eq!(
        scene.primitives.len(),
        results.len(),
        "one result per primitive"
    );
    let json = std::mem::take(&mut scene.json);
    write(&scene, json, results, Some(format), output)
}

/// Writes `scene` as it is, without computing or adding tangents (for `tbn generate`).
pub fn write_gltf_without_tangents(scene: &Scene, output: &Path) -> Result<Vec<String>> {
    let unchanged: Vec<Tangents> = scene
        .primitives
        .iter()
        .map(|p| Tangents::unchanged(&p.mesh))
        .collect();
    write(scene, scene.json.clone(), &unchanged, None, output)
}

/// Writes `json` (the scene's document, to be changed into the output's) with the scene's data
/// and, with a `tangent_format`, the computed tangents stored that way.
fn write(
    scene: &Scene,
    mut json: Value,
    results: &[Tangents],
    tangent_format: Option<TangentFormat>,
    output: &Path,
) -> Result<Vec<String>> {
    if let Some(format) = tangent_format.filter(|f| f.gltf_component_type().is_none()) {
        return Err(Error::Usage(format!(
            "glTF has no TANGENT type for {}: write float, snorm16 or snorm8",
            format.name()
        )));
    }
    let binary = output
        .extension()
        .map(|e| e.eq_ignore_ascii_case("glb"))
        .unwrap_or(false);
    super::check_output(output, &scene.reads)?;
    // The processed primitives get new data; their old accessors are referenced no more.
    let slots = scene
        .primitives
        .iter()
        .map(|p| (p.mesh_index, p.primitive_index))
        .chain(
            scene
                .copies
                .iter()
                .map(|c| (c.mesh_index, c.primitive_index)),
        );
    for (mesh_index, primitive_index) in slots {
        if let Some(slot) =
            json["meshes"][mesh_index]["primitives"][primitive_index].as_object_mut()
        {
            for key in ["attributes", "indices", "targets"] {
                slot.remove(key);
            }
        }
    }
    let new_bytes: usize = scene
        .primitives
        .iter()
        .zip(results)
        .map(|(primitive, result)| {
            let per_vertex: usize = primitive
                .attributes
                .iter()
                .chain(primitive.targets.iter().flatten())
                .map(|a| a.element_size.next_multiple_of(4) + 4)
                .sum();
            per_vertex * result.source.len()
                + (20 + 16 * result.morph_targets.len()) * result.tangents.len()
                + 4 * result.indices.len()
        })
        .sum();
    let mut assembly = keep_input_data(scene, &mut json, new_bytes)?;
    let mut warnings = Vec::new();
    let mut quantized_tangents = false;
    embed_images(scene, &mut json, &mut assembly, &mut warnings)?;

    for (primitive, result) in scene.primitives.iter().zip(results) {
        let mut attributes = Map::new();
        for attribute in &primitive.attributes {
            let accessor = assembly.push_attribute(attribute, &result.source);
            attributes.insert(attribute.semantic.clone(), accessor.into());
        }
        if let Some(format) = tangent_format.filter(|_| primitive.compute) {
            let (Some(bytes), Some(component_type)) = (
                format.encode_for_gltf(&result.tangents),
                format.gltf_component_type(),
            ) else {
                unreachable!("write checked the format first");
            };
            let view = assembly.push_view(&bytes, Some(ARRAY_BUFFER), None);
            let mut accessor =
                NewAccessor::new(view, component_type, result.tangents.len(), "VEC4");
            accessor.normalized = format != TangentFormat::Float;
            assembly.accessors.push(Entry::New(accessor));
            attributes.insert("TANGENT".into(), (assembly.accessors.len() - 1).into());
            quantized_tangents |= format != TangentFormat::Float;
        }
        let index_view = assembly.push_view(
            bytemuck::cast_slice(&result.indices),
            Some(ELEMENT_ARRAY_BUFFER),
            None,
        );
        assembly.accessors.push(Entry::New(NewAccessor::new(
            index_view,
            5125,
            result.indices.len(),
            "SCALAR",
        )));
        let indices = assembly.accessors.len() - 1;
        // A computed primitive's targets get their own TANGENT displacements (float: the
        // difference of two unit vectors needs [-2, 2]) in place of the file's.
        let computed = tangent_format.is_some() && primitive.compute;
        let targets: Vec<Value> = primitive
            .targets
            .iter()
            .enumerate()
            .map(|(k, target)| {
                let mut map: Map<String, Value> = target
                    .iter()
                    .filter(|a| !(computed && a.semantic == "TANGENT"))
                    .map(|a| {
                        (
                            a.semantic.clone(),
                            assembly.push_attribute(a, &result.source).into(),
                        )
                    })
                    .collect();
                // All zeros (a target that moves the tangents nowhere): nothing to write.
                let moved = |d: &&Vec<[f32; 3]>| d.iter().any(|v| *v != [0.0; 3]);
                if let Some(displacements) = result
                    .morph_targets
                    .get(k)
                    .and_then(Option::as_ref)
                    .filter(moved)
                    .filter(|_| computed)
                {
                    let view = assembly.push_view(
                        bytemuck::cast_slice(displacements),
                        Some(ARRAY_BUFFER),
                        None,
                    );
                    assembly.accessors.push(Entry::New(NewAccessor::new(
                        view,
                        FLOAT,
                        displacements.len(),
                        "VEC3",
                    )));
                    map.insert("TANGENT".into(), (assembly.accessors.len() - 1).into());
                }
                Value::Object(map)
            })
            .collect();
        let slot =
            &mut json["meshes"][primitive.mesh_index]["primitives"][primitive.primitive_index];
        slot["attributes"] = Value::Object(attributes);
        slot["indices"] = indices.into();
        slot["mode"] = 4.into();
        if !targets.is_empty() {
            slot["targets"] = Value::Array(targets);
        }
    }
    if quantized_tangents {
        // Integer tangents are KHR_mesh_quantization's; a reader without it must refuse the
        // file rather than misread it.
        for list in ["extensionsUsed", "extensionsRequired"] {
            let names = json[list].as_array().cloned().unwrap_or_default();
            if !names.iter().any(|n| n == "KHR_mesh_quantization") {
                let mut names = names;
                names.push("KHR_mesh_quantization".into());
                json[list] = Value::Array(names);
            }
        }
    }
    for copy in &scene.copies {
        let of = &scene.primitives[copy.of];
        let written = json["meshes"][of.mesh_index]["primitives"][of.primitive_index].clone();
        let slot = &mut json["meshes"][copy.mesh_index]["primitives"][copy.primitive_index];
        for key in ["attributes", "indices", "mode", "targets"] {
            if let Some(value) = written.get(key) {
                slot[key] = value.clone();
            }
        }
    }

    let mut blob = assembly.blob;
    let mut buffer = json!({ "byteLength": blob.len() });
    let bin = if binary {
        None
    } else {
        let plan = plan_bin(output, &scene.reads)?;
        buffer["uri"] = percent_encode(&plan.name).into();
        warnings.extend(plan.warning.clone());
        Some(plan)
    };
    json["buffers"] = json!([buffer]);
    let rest = json.as_object_mut().expect("a glTF document is an object");
    rest.shift_remove("accessors");
    rest.shift_remove("bufferViews");
    let document = Document {
        rest,
        accessors: &assembly.accessors,
        views: &assembly.views,
    };
    let mut text =
        serde_json::to_vec(&document).map_err(|e| Error::format(output, e.to_string()))?;
    match bin {
        None => {
            let header = glb_header(&mut text, &mut blob).ok_or_else(|| {
                Error::format(
                    output,
                    "the output would pass the 4 GiB limit of a .glb; write .gltf instead",
                )
            })?;
            let bin_header = &header[20..];
            let pieces: &[&[u8]] = if blob.is_empty() {
                &[&header[..20], &text]
            } else {
                &[&header[..20], &text, bin_header, &blob]
            };
            write_files(&[Target {
                path: output.to_path_buf(),
                placement: Placement::Replace,
                pieces,
            }])?;
        }
        Some(plan) => {
            // The `.bin` under a name nothing else uses, then the `.gltf` that names it: a
            // reader finds the old pair or the new one, whenever the run stops.
            write_files(&[
                Target {
                    path: plan.path.clone(),
                    placement: Placement::New,
                    pieces: &[&blob],
                },
                Target {
                    path: output.to_path_buf(),
                    placement: Placement::Replace,
                    pieces: &[&text],
                },
            ])?;
            for stale in &plan.stale {
                let _ = std::fs::remove_file(stale);
            }
        }
    }
    Ok(warnings)
}

/// Where a `.gltf` output's buffer goes.
struct BinPlan {
    /// A name beside the output that does not exist yet: `<stem>.bin`, else `<stem>-<n>.bin`.
    path: PathBuf,
    /// Its file name, which the `.gltf` names.
    name: String,
    /// The buffers of the tbn output being replaced, removed once the new one is in place.
    stale: Vec<PathBuf>,
    /// Said when `<stem>.bin` belongs to something else and another name was taken.
    warning: Option<String>,
}

fn plan_bin(output: &Path, reads: &[FileId]) -> Result<BinPlan> {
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

/// Extensions that name no accessor, bufferView or buffer: a file using only these has all its
/// references to binary data in the places [`visit_accessor_references`] and
/// [`visit_view_references`] know.
fn names_no_binary_data(extension: &str) -> bool {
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

/// An empty output buffer with room for `bytes`, or [`Error::OutOfMemory`].
fn output_buffer(scene: &Scene, bytes: usize) -> Result<Vec<u8>> {
    let mut blob = Vec::new();
    blob.try_reserve_exact(bytes).map_err(|_| {
        Error::OutOfMemory(format!(
            "{}: the output buffer needs {} MiB",
            scene.path.display(),
            bytes.div_ceil(1 << 20)
        ))
    })?;
    Ok(blob)
}

/// Starts the output's buffer with the input data it still needs, and `json`'s accessors and
/// bufferViews with theirs, renumbered. When the document uses only extensions that
/// [`names_no_binary_data`], that is the bufferViews still referenced (by accessors other than
/// the replaced primitives' and by images), each at its old offset modulo 16 so every accessor
/// keeps its alignment; the replaced attributes are dropped. Otherwise every input buffer is
/// copied whole, as it is. `extra` is the room to reserve for the new data.
fn keep_input_data(scene: &Scene, json: &mut Value, extra: usize) -> Result<Assembly> {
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
        let mut assembly = Assembly {
            blob: output_buffer(
                scene,
                scene.buffers.iter().map(|b| b.len() + 16).sum::<usize>() + extra,
            )?,
            views: Vec::with_capacity(views.len()),
            accessors: accessors.into_iter().map(Entry::Kept).collect(),
        };
        let mut bases = Vec::with_capacity(scene.buffers.len());
        for data in &scene.buffers {
            while assembly.blob.len() % 16 != 0 {
                assembly.blob.push(0);
            }
            bases.push(assembly.blob.len());
            assembly.blob.extend_from_slice(data);
        }
        for mut view in views {
            let buffer = get_usize(&view, "buffer").unwrap_or(0);
            let offset = get_usize(&view, "byteOffset").unwrap_or(0);
            view["buffer"] = 0.into();
            view["byteOffset"] = (bases.get(buffer).copied().unwrap_or(0) + offset).into();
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
    let kept: Vec<(Value, &[u8], usize)> = views
        .into_iter()
        .zip(&view_map)
        .enumerate()
        .filter(|(_, (_, new))| new.is_some())
        .map(|(index, (view, _))| {
            let buffer = get_usize(&view, "buffer").unwrap_or(0);
            let offset = get_usize(&view, "byteOffset").unwrap_or(0);
            let length = get_usize(&view, "byteLength").unwrap_or(0);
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
            Ok((view, bytes, offset))
        })
        .collect::<Result<_>>()?;
    let mut assembly = Assembly {
        blob: output_buffer(
            scene,
            kept.iter().map(|(_, b, _)| b.len() + 16).sum::<usize>() + extra,
        )?,
        views: Vec::with_capacity(kept.len()),
        accessors: accessors.into_iter().map(Entry::Kept).collect(),
    };
    for (mut view, bytes, offset) in kept {
        while assembly.blob.len() % 16 != offset % 16 {
            assembly.blob.push(0);
        }
        view["buffer"] = 0.into();
        view["byteOffset"] = assembly.blob.len().into();
        assembly.blob.extend_from_slice(bytes);
        assembly.views.push(Entry::Kept(view));
    }
    Ok(assembly)
}

/// Moves images that name a file beside the input into the output buffer, so the output is
/// self-contained wherever it is written. Images that cannot be read keep their uri.
fn embed_images(
    scene: &Scene,
    json: &mut Value,
    assembly: &mut Assembly,
    warnings: &mut Vec<String>,
) -> Result<()> {
    let folder = folder_of(&scene.path);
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
            crate::memory::ensure_memory(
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
                    // The output buffer grows by the image (and may move while it does).
                    crate::memory::ensure_memory(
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
            Err(e @ Error::OutOfMemory(_)) => return Err(e),
            Err(e) => warnings.push(format!("{e}; uri kept")),
        }
    }
    Ok(())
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

fn percent_encode(name: &str) -> String {
    name.bytes()
        .map(|b| match b {
            b'A'..=b'Z' | b'a'..=b'z' | b'0'..=b'9' | b'-' | b'_' | b'.' | b'~' => {
                (b as char).to_string()
            }
            _ => format!("%{b:02X}"),
        })
        .collect()
}

/// Pads `json` (spaces) and `bin` (zeros) to 4 bytes and returns the GLB header (12 bytes),
/// the JSON chunk header (8) and the BIN chunk header (8) for them, or `None` when the file
/// would not fit the format's 32-bit length. The file is header, `json`, BIN header, `bin`
/// (the last two only when `bin` is not empty).
fn glb_header(json: &mut Vec<u8>, bin: &mut Vec<u8>) -> Option<[u8; 28]> {
    json.resize(json.len().next_multiple_of(4), b' ');
    bin.resize(bin.len().next_multiple_of(4), 0);
    let total = 12 + 8 + json.len() + if bin.is_empty() { 0 } else { 8 + bin.len() };
    let mut header = [0u8; 28];
    let words = [
        u32::from_le_bytes(*GLB_MAGIC),
        2,
        u32::try_from(total).ok()?,
        json.len() as u32,
        CHUNK_JSON,
        bin.len() as u32,
        CHUNK_BIN,
    ];
    for (slot, word) in header.chunks_exact_mut(4).zip(words) {
        slot.copy_from_slice(&word.to_le_bytes());
    }
    Some(header)
}

/// The encoded bytes (PNG, JPEG, ...) of the normal texture of `primitive`'s material, if it
/// has one that can be read: a bufferView, a base64 `data:` uri, or a file beside the input.
pub fn normal_texture_bytes(scene: &Scene, primitive: &ScenePrimitive) -> Option<Vec<u8>> {
    let json = &scene.json;
    let material = json["meshes"][primitive.mesh_index]["primitives"][primitive.primitive_index]
        ["material"]
        .as_u64()?;
    let texture = json["materials"][material as usize]["normalTexture"]["index"].as_u64()?;
    let image = json["textures"][texture as usize]["source"].as_u64()?;
    let image = &json["images"][image as usize];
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
