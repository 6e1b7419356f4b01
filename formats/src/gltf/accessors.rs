//! Bounds-checked accessor reads: component types, strides, normalized integers and sparse
//! substitution, as vectors of floats or indices.

use super::FLOAT;
use crate::error::{Error, Result};
use crate::{Limits, RawAttribute, Sparse};
use serde_json::Value;
use std::path::Path;

/// What accessor reads need: the document, its buffers and where errors point.
pub(super) struct Source<'a> {
    pub(super) path: &'a Path,
    pub(super) json: &'a Value,
    pub(super) buffers: &'a [Vec<u8>],
    pub(super) limits: &'a Limits,
    /// Bytes of zero-filled accessor data made so far.
    pub(super) zero_filled: std::cell::Cell<usize>,
}

/// A dense copy of an accessor's elements.
pub(super) struct AccessorData {
    pub(super) component_type: u32,
    pub(super) kind: String,
    pub(super) normalized: bool,
    pub(super) count: usize,
    pub(super) components: usize,
    pub(super) bytes: Vec<u8>,
    pub(super) sparse: Option<Sparse>,
}

pub(super) fn component_size(component_type: u32) -> Option<usize> {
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
pub(super) fn element_size(kind: &str, component_size: usize, components: usize) -> usize {
    let columns = match kind {
        "MAT2" => 2,
        "MAT3" => 3,
        "MAT4" => 4,
        _ => return component_size * components,
    };
    columns * (component_size * components / columns).next_multiple_of(4)
}

/// The component at the start of `bytes` as stored (little-endian, not normalized).
pub(super) fn component_value(component_type: u32, bytes: &[u8]) -> f64 {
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

/// An empty vector with room for `bytes` bytes, or an out-of-memory error naming `what` if the
/// system refuses them.
fn with_room_for(bytes: usize, path: &Path, what: &str) -> Result<Vec<u8>> {
    tbn::ensure_memory(bytes, &format!("{}: {what}", path.display()))?;
    let mut data = Vec::new();
    data.try_reserve_exact(bytes).map_err(|_| {
        Error::OutOfMemory(format!(
            "{}: {what} needs {} MiB, which the system refused",
            path.display(),
            bytes.div_ceil(1 << 20)
        ))
    })?;
    Ok(data)
}

pub(super) fn get_usize(object: &Value, key: &str) -> Option<usize> {
    object.get(key).and_then(Value::as_u64).map(|v| v as usize)
}

impl Source<'_> {
    pub(super) fn error(&self, message: String) -> Error {
        Error::format(self.path, message)
    }

    /// The bytes of bufferView `index` (checked against its buffer).
    pub(super) fn view_bytes(&self, index: usize, what: &str) -> Result<(&[u8], Option<usize>)> {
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
    pub(super) fn accessor(&self, index: usize, what: &str) -> Result<AccessorData> {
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
            // Copied into reserved room: the pages are first touched by the copy, not by
            // zeros written before it.
            bytes = with_room_for(total, self.path, &here)?;
            if stride == element {
                bytes.extend_from_slice(&view[offset..offset + count * element]);
            } else {
                for i in 0..count {
                    let at = offset + i * stride;
                    bytes.extend_from_slice(&view[at..at + element]);
                }
            }
        }
        if view_index.is_none() {
            bytes = with_room_for(total, self.path, &here)?;
            bytes.resize(total, 0);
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

    pub(super) fn apply_sparse(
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

    pub(super) fn raw_attribute(
        &self,
        semantic: &str,
        index: usize,
        what: &str,
    ) -> Result<RawAttribute> {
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

/// Accessor `index` of `scene`'s document as float vectors of `N` components (normalised
/// integers scaled, as glTF reads them), e.g. EXT_mesh_gpu_instancing's per-instance
/// transforms. Read within the default [`Limits`].
pub fn accessor_vectors<const N: usize>(
    scene: &crate::Scene,
    index: usize,
) -> Result<Vec<[f32; N]>> {
    let limits = Limits::default();
    let source = Source {
        path: &scene.path,
        json: &scene.json,
        buffers: &scene.buffers,
        limits: &limits,
        zero_filled: Default::default(),
    };
    let what = format!("accessors[{index}]");
    let attribute = source.raw_attribute("", index, &what)?;
    to_vectors(&attribute, &what, &scene.path, true)
}

/// Whether the document uses KHR_mesh_quantization (which allows more attribute types).
pub(crate) fn uses_quantization(json: &Value) -> bool {
    json["extensionsUsed"]
        .as_array()
        .is_some_and(|used| used.iter().any(|e| e == "KHR_mesh_quantization"))
}

/// A `TEXCOORD_n` attribute as the math reads it: floats (normalised integers scaled), v-up.
pub(crate) fn texture_coordinates(
    attribute: &RawAttribute,
    what: &str,
    path: &Path,
    quantized: bool,
) -> Result<Vec<[f32; 2]>> {
    Ok(crate::flip_v(&to_vectors(
        attribute, what, path, quantized,
    )?))
}

/// Float vectors from a raw attribute: floats as they are, normalised integers scaled to [0, 1].
/// The attribute's elements as float vectors. Without KHR_mesh_quantization (`quantized`) only
/// the core types (float, normalized unsigned bytes and shorts) are read.
pub(crate) fn to_vectors<const N: usize>(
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
pub(super) fn triangle_indices(mode: u64, list: Vec<u32>) -> Vec<u32> {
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
