//! The output's new buffer views and accessors, assembled next to the kept ones.

use super::accessors::{component_size, component_value};
use super::{ARRAY_BUFFER, FLOAT};
use crate::error::{Error, Result};
use crate::meshopt::{encode_indices, encode_rows, stream_json, Stream};
use crate::{RawAttribute, Scene, Sparse};
use serde_json::{json, Map, Value};

/// How one rewritten stream is encoded.
#[derive(Clone, Copy)]
pub(super) struct Coding<'a> {
    /// The input stream it replaces (or follows).
    stream: &'a Stream,
    /// Whether the attribute's elements are the stream's rows as decoded, so that its filtered
    /// rows can be copied.
    keeps_filter: bool,
}

impl<'a> Coding<'a> {
    /// Coded as `stream`; `keeps_filter` when the attribute's elements are its decoded rows.
    pub(super) fn new(stream: &'a Stream, keeps_filter: bool) -> Self {
        Coding {
            stream,
            keeps_filter,
        }
    }

    /// The same stream's extension, mode and version, with no filter (for data of its own).
    pub(super) fn without_filter(self) -> Self {
        Coding {
            keeps_filter: false,
            ..self
        }
    }
}

/// The output buffer being assembled: one binary blob, with its bufferViews and accessors.
pub(super) struct Assembly {
    pub(super) blob: Vec<u8>,
    pub(super) views: Vec<Entry<NewView>>,
    pub(super) accessors: Vec<Entry<NewAccessor>>,
    /// Bytes of the meshopt fallback buffer (buffer 1) the compressed views decode into.
    pub(super) fallback: usize,
    /// The meshopt extensions the compressed views use.
    pub(super) compression: Vec<&'static str>,
}

/// An accessor or bufferView of the output: one kept from the input as it was, or a new one,
/// typed (a JSON tree of each took about 1 KB; documents of many primitives have millions).
#[derive(serde::Serialize)]
#[serde(untagged)]
pub(super) enum Entry<T> {
    Kept(Value),
    New(T),
}

#[derive(serde::Serialize)]
#[serde(rename_all = "camelCase")]
pub(super) struct NewView {
    buffer: u32,
    byte_offset: usize,
    byte_length: usize,
    #[serde(skip_serializing_if = "Option::is_none")]
    byte_stride: Option<usize>,
    #[serde(skip_serializing_if = "Option::is_none")]
    target: Option<u32>,
    #[serde(skip_serializing_if = "Option::is_none")]
    extensions: Option<Value>,
}

#[derive(serde::Serialize)]
#[serde(rename_all = "camelCase")]
pub(super) struct NewAccessor {
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(super) buffer_view: Option<usize>,
    pub(super) component_type: u32,
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub(super) normalized: bool,
    pub(super) count: usize,
    #[serde(rename = "type")]
    pub(super) kind: &'static str,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(super) min: Option<Value>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(super) max: Option<Value>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(super) sparse: Option<Value>,
}

impl NewAccessor {
    pub(super) fn new(buffer_view: usize, component_type: u32, count: usize, kind: &str) -> Self {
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
pub(super) struct Document<'a> {
    #[serde(flatten)]
    pub(super) rest: &'a Map<String, Value>,
    pub(super) accessors: &'a [Entry<NewAccessor>],
    #[serde(rename = "bufferViews")]
    pub(super) views: &'a [Entry<NewView>],
}

/// An empty output buffer with room for `bytes`, or [`Error::OutOfMemory`].
pub(super) fn output_buffer(scene: &Scene, bytes: usize) -> Result<Vec<u8>> {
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

impl Assembly {
    /// An empty assembly over `blob`, with room for `views` bufferViews.
    pub(super) fn new(blob: Vec<u8>, views: usize, accessors: Vec<Value>) -> Self {
        Assembly {
            blob,
            views: Vec::with_capacity(views),
            accessors: accessors.into_iter().map(Entry::Kept).collect(),
            fallback: 0,
            compression: Vec::new(),
        }
    }

    /// Room for `length` decoded bytes in the fallback buffer: their offset there.
    pub(super) fn reserve_fallback(&mut self, length: usize, extension: &'static str) -> usize {
        let offset = self.fallback.next_multiple_of(16);
        self.fallback = offset + length;
        if !self.compression.contains(&extension) {
            self.compression.push(extension);
        }
        offset
    }

    /// Appends a compressed bufferView: `encoded` (the stream `stream` describes, its
    /// `byteOffset` set here) into the blob, decoding to `decoded_length` bytes of the fallback
    /// buffer.
    pub(super) fn push_stream(
        &mut self,
        encoded: &[u8],
        mut stream: Value,
        extension: &'static str,
        decoded_length: usize,
        target: Option<u32>,
        stride: Option<usize>,
    ) -> usize {
        let start = self.blob.len().next_multiple_of(4);
        self.blob.resize(start, 0);
        self.blob.extend_from_slice(encoded);
        stream["byteOffset"] = start.into();
        let byte_offset = self.reserve_fallback(decoded_length, extension);
        self.views.push(Entry::New(NewView {
            buffer: 1,
            byte_offset,
            byte_length: decoded_length,
            byte_stride: stride,
            target,
            extensions: Some(json!({ extension: stream })),
        }));
        self.views.len() - 1
    }

    pub(super) fn push_view(
        &mut self,
        bytes: &[u8],
        target: Option<u32>,
        stride: Option<usize>,
    ) -> usize {
        self.push_view_with(bytes.len(), target, stride, |view| {
            view.copy_from_slice(bytes)
        })
    }

    /// Appends a bufferView of `length` bytes (4-aligned) that `fill` writes in place.
    pub(super) fn push_view_with(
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
            extensions: None,
        }));
        self.views.len() - 1
    }

    /// A vertex attribute accessor: `attribute`'s elements for `source`, each element padded to
    /// 4 bytes as glTF requires of vertex data. POSITION gets its min and max. A sparse
    /// attribute stays sparse: its base (zeros, or the base's elements for `source`) and a
    /// sparse section setting every element copied from a set one. A dense attribute with a
    /// `coding` is written compressed.
    pub(super) fn push_attribute(
        &mut self,
        attribute: &RawAttribute,
        source: &[u32],
        coding: Option<Coding>,
    ) -> usize {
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
        let view = match (&sparse, coding) {
            (None, Some(coding)) => Some(self.push_compressed_attribute(attribute, source, coding)),
            (None, None) => Some(self.push_view_with(
                source.len() * stride,
                Some(ARRAY_BUFFER),
                stated_stride,
                |out| attribute.gather_into(source, stride, out),
            )),
            (
                Some(Sparse {
                    base: Some(base), ..
                }),
                _,
            ) => Some(self.push_view_with(
                source.len() * stride,
                Some(ARRAY_BUFFER),
                stated_stride,
                |out| {
                    for (slot, item) in out.chunks_exact_mut(stride).zip(base.chunks_exact(size)) {
                        slot[..size].copy_from_slice(item);
                    }
                },
            )),
            (Some(Sparse { base: None, .. }), _) => None,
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

impl Assembly {
    /// Appends `rows` (`count` rows of `stride` bytes) as a compressed vertex bufferView coded
    /// as `coding` says, with `filter` (the filter the rows are already in).
    fn push_rows(&mut self, rows: &[u8], stride: usize, coding: Coding, filter: &str) -> usize {
        let version = if coding.stream.mode == "ATTRIBUTES" {
            coding.stream.version
        } else {
            0
        };
        let encoded = encode_rows(rows, stride, version);
        let count = rows.len() / stride;
        let json = stream_json(0, encoded.len(), stride, count, "ATTRIBUTES", filter);
        self.push_stream(
            &encoded,
            json,
            coding.stream.extension,
            rows.len(),
            Some(super::ARRAY_BUFFER),
            Some(stride),
        )
    }

    /// Appends the elements `source[0], source[1], ...` of `attribute` (dense), each padded to
    /// 4 bytes, as a compressed bufferView coded as `coding` says.
    pub(super) fn push_compressed_attribute(
        &mut self,
        attribute: &RawAttribute,
        source: &[u32],
        coding: Coding,
    ) -> usize {
        let stride = attribute.element_size.next_multiple_of(4);
        let mut rows = vec![0u8; source.len() * stride];
        let filtered = coding
            .stream
            .filtered
            .as_deref()
            .filter(|_| coding.keeps_filter);
        match filtered {
            Some(filtered) => {
                for (row, &s) in rows.chunks_exact_mut(stride).zip(source) {
                    let start = s as usize * stride;
                    row.copy_from_slice(&filtered[start..start + stride]);
                }
                self.push_rows(&rows, stride, coding, &coding.stream.filter)
            }
            None => {
                attribute.gather_into(source, stride, &mut rows);
                self.push_rows(&rows, stride, coding, "NONE")
            }
        }
    }

    /// Appends vertex data (`rows` of `stride` bytes, already in the output's layout) as a
    /// compressed bufferView with no filter.
    pub(super) fn push_compressed_rows(
        &mut self,
        rows: &[u8],
        stride: usize,
        coding: Coding,
    ) -> usize {
        self.push_rows(rows, stride, coding, "NONE")
    }

    /// Appends a triangle list (32-bit indices) as a compressed bufferView. meshoptimizer's
    /// triangle codec (`TRIANGLES`, what the input used unless it was an `INDICES` stream) may
    /// rotate a triangle's corners; the corners are written in tbn's order, so it is used only
    /// when it gives them back as they are, and the sequence codec (`INDICES`, exact) otherwise.
    pub(super) fn push_compressed_indices(
        &mut self,
        indices: &[u32],
        vertex_count: usize,
        coding: Coding,
    ) -> usize {
        let triangles = (coding.stream.mode != "INDICES")
            .then(|| encode_indices(indices, vertex_count, "TRIANGLES"))
            .filter(|encoded| {
                meshopt::decode_index_buffer::<u32>(encoded, indices.len())
                    .is_ok_and(|decoded| decoded == indices)
            });
        let (mode, encoded) = match triangles {
            Some(encoded) => ("TRIANGLES", encoded),
            None => ("INDICES", encode_indices(indices, vertex_count, "INDICES")),
        };
        let json = stream_json(0, encoded.len(), 4, indices.len(), mode, "NONE");
        self.push_stream(
            &encoded,
            json,
            coding.stream.extension,
            indices.len() * 4,
            Some(super::ELEMENT_ARRAY_BUFFER),
            None,
        )
    }
}
