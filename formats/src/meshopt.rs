//! EXT_meshopt_compression and KHR_meshopt_compression, decoded with meshoptimizer's own decoder
//! (the `meshopt` crate): every compressed bufferView becomes a plain one over a buffer of its
//! own, filters undone, and the extension leaves the document. What each compressed view was
//! is kept ([`Compression`]), so that the output is written compressed the same way: the
//! streams tbn does not change are copied as they were, and the ones it rewrites (the split
//! vertices, the new indices and TANGENT) are encoded with meshoptimizer's encoder, in the
//! input stream's mode, codec version and filter.

use crate::error::{Error, Result};
use serde_json::Value;
use std::path::Path;

/// The extension names, the older first.
pub(super) const NAMES: [&str; 2] = ["EXT_meshopt_compression", "KHR_meshopt_compression"];

/// Whether `buffer` is a meshopt fallback buffer (no data of its own: the compressed views
/// stand in for it).
pub(super) fn is_fallback(buffer: &Value) -> bool {
    NAMES
        .iter()
        .any(|name| buffer["extensions"][name]["fallback"].as_bool() == Some(true))
}

/// How the input compressed its bufferViews, for writing the output the same way.
#[derive(Debug, Clone, Default)]
pub struct Compression {
    /// How many of the scene's buffers came from the file (the ones after them hold the
    /// decoded views, which a compressed output does not need).
    pub(crate) file_buffers: usize,
    /// Per input bufferView, the stream it was decoded from, if it was compressed.
    pub(crate) views: Vec<Option<Stream>>,
}

/// One compressed bufferView of the input.
#[derive(Debug, Clone)]
pub(crate) struct Stream {
    /// The extension that declared it.
    pub(crate) extension: &'static str,
    /// Where the encoded bytes lie in the scene's buffers.
    pub(crate) buffer: usize,
    pub(crate) offset: usize,
    pub(crate) length: usize,
    /// Its elements once decoded.
    pub(crate) count: usize,
    pub(crate) stride: usize,
    /// `ATTRIBUTES`, `TRIANGLES` or `INDICES`.
    pub(crate) mode: String,
    /// The vertex filter (`NONE` for index streams).
    pub(crate) filter: String,
    /// The codec version its header names.
    pub(crate) version: i32,
    /// With a filter: the decoded rows before the filter was undone. Rows copied from these
    /// and encoded with the same filter decode to exactly the input's rows (every filter works
    /// row by row), which encoding the unfiltered values again would not promise.
    pub(crate) filtered: Option<Vec<u8>>,
}

impl Stream {
    /// The stream's own JSON, for a view whose encoded bytes start at `offset` of buffer 0.
    pub(crate) fn extension_json(&self, offset: usize) -> Value {
        stream_json(
            offset,
            self.length,
            self.stride,
            self.count,
            &self.mode,
            &self.filter,
        )
    }
}

/// The `EXT_meshopt_compression` object of a view over bytes `offset..+length` of buffer 0.
pub(crate) fn stream_json(
    offset: usize,
    length: usize,
    stride: usize,
    count: usize,
    mode: &str,
    filter: &str,
) -> Value {
    let mut stream = serde_json::json!({
        "buffer": 0,
        "byteOffset": offset,
        "byteLength": length,
        "byteStride": stride,
        "count": count,
        "mode": mode,
    });
    if filter != "NONE" {
        stream["filter"] = filter.into();
    }
    stream
}

/// Encodes `rows` (elements of `stride` bytes, a multiple of 4 up to 256) with meshoptimizer's
/// vertex codec at `version`.
pub(crate) fn encode_rows(rows: &[u8], stride: usize, version: i32) -> Vec<u8> {
    fn at<const N: usize>(rows: &[u8], version: i32) -> Vec<u8> {
        let typed: Vec<[u8; N]> = bytemuck::pod_collect_to_vec(rows);
        meshopt::encode_vertex_buffer_level(&typed, 2, Some(version))
            .expect("the vertex encoder does not fail on whole rows")
    }
    macro_rules! strides {
        ($($n:literal)*) => {
            match stride {
                $($n => at::<$n>(rows, version),)*
                _ => unreachable!("vertex rows are 4 to 256 bytes, a multiple of 4: {stride}"),
            }
        };
    }
    strides!(4 8 12 16 20 24 28 32 36 40 44 48 52 56 60 64 68 72 76 80 84 88 92 96 100 104 108
        112 116 120 124 128 132 136 140 144 148 152 156 160 164 168 172 176 180 184 188 192 196
        200 204 208 212 216 220 224 228 232 236 240 244 248 252 256)
}

/// Encodes a triangle list with meshoptimizer's index codec (`TRIANGLES`), or any index list
/// with its sequence codec (`INDICES`).
pub(crate) fn encode_indices(indices: &[u32], vertex_count: usize, mode: &str) -> Vec<u8> {
    let encoded = if mode == "TRIANGLES" {
        meshopt::encode_index_buffer(indices, vertex_count)
    } else {
        meshopt::encode_index_sequence(indices, vertex_count)
    };
    encoded.expect("the index encoder does not fail on whole triangles")
}

/// A byte array of `N` bytes, for the decoder's typed interface at a stride known at run time.
#[derive(Clone, Copy)]
#[repr(transparent)]
struct Bytes<const N: usize>([u8; N]);

impl<const N: usize> Default for Bytes<N> {
    fn default() -> Self {
        Bytes([0; N])
    }
}

/// meshopt's vertex decoder for `count` elements of `stride` bytes.
fn decode_vertices(encoded: &[u8], count: usize, stride: usize) -> Option<Vec<u8>> {
    fn at<const N: usize>(encoded: &[u8], count: usize) -> Option<Vec<u8>> {
        let decoded: Vec<Bytes<N>> = meshopt::decode_vertex_buffer(encoded, count).ok()?;
        Some(decoded.into_iter().flat_map(|b| b.0).collect())
    }
    macro_rules! strides {
        ($($n:literal)*) => {
            match stride {
                $($n => at::<$n>(encoded, count),)*
                _ => None,
            }
        };
    }
    strides!(4 8 12 16 20 24 28 32 36 40 44 48 52 56 60 64 68 72 76 80 84 88 92 96 100 104 108
        112 116 120 124 128 132 136 140 144 148 152 156 160 164 168 172 176 180 184 188 192 196
        200 204 208 212 216 220 224 228 232 236 240 244 248 252 256)
}

/// Undoes a vertex filter in place.
fn unfilter(data: &mut Vec<u8>, filter: &str, stride: usize) -> Option<()> {
    fn with<T: bytemuck::Pod>(data: &mut Vec<u8>, f: impl FnOnce(&mut [T])) {
        let mut typed: Vec<T> = bytemuck::pod_collect_to_vec(data);
        f(&mut typed);
        *data = bytemuck::cast_slice(&typed).to_vec();
    }
    fn exponential<const N: usize>(data: &mut Vec<u8>) {
        with::<[u32; N]>(data, meshopt::decode_filter_exp);
    }
    match (filter, stride) {
        ("NONE", _) => {}
        ("OCTAHEDRAL", 4) => with::<[i8; 4]>(data, meshopt::decode_filter_oct),
        ("OCTAHEDRAL", 8) => with::<[i16; 4]>(data, meshopt::decode_filter_oct),
        ("QUATERNION", 8) => with::<[i16; 4]>(data, meshopt::decode_filter_quat),
        ("COLOR", 4) => with::<[u8; 4]>(data, meshopt::decode_filter_color),
        ("COLOR", 8) => with::<[u16; 4]>(data, meshopt::decode_filter_color),
        ("EXPONENTIAL", 4) => exponential::<1>(data),
        ("EXPONENTIAL", 8) => exponential::<2>(data),
        ("EXPONENTIAL", 12) => exponential::<3>(data),
        ("EXPONENTIAL", 16) => exponential::<4>(data),
        _ => return None,
    }
    Some(())
}

/// Decodes one compressed view's stream (`mode`, `count` elements of `stride` bytes), whose
/// shape [`check_stream`] accepted.
fn decode(encoded: &[u8], mode: &str, count: usize, stride: usize) -> Option<Vec<u8>> {
    let indices = |decoded: std::result::Result<Vec<u32>, _>| -> Option<Vec<u8>> {
        Some(bytemuck::cast_slice(&decoded.ok()?).to_vec())
    };
    let short = |decoded: std::result::Result<Vec<u16>, _>| -> Option<Vec<u8>> {
        Some(bytemuck::cast_slice(&decoded.ok()?).to_vec())
    };
    match (mode, stride) {
        ("ATTRIBUTES", _) => decode_vertices(encoded, count, stride),
        ("TRIANGLES", 4) => indices(meshopt::decode_index_buffer::<u32>(encoded, count)),
        ("TRIANGLES", 2) => short(meshopt::decode_index_buffer::<u16>(encoded, count)),
        ("INDICES", 4) => indices(meshopt::decode_index_sequence::<u32>(encoded, count)),
        ("INDICES", 2) => short(meshopt::decode_index_sequence::<u16>(encoded, count)),
        _ => None,
    }
}

/// Vertices per block of meshoptimizer's vertex codec (`getVertexBlockSize`).
fn vertex_block(stride: u64) -> u64 {
    ((8192 / stride) & !15).min(256)
}

/// Checks a stream's shape against every precondition meshoptimizer's decoders assert (an
/// assertion there aborts the process) and against the format's own bounds, before anything
/// is allocated: `Err` says what is wrong. The smallest encoding of `count` elements (the
/// format's floor, so a stream shorter than it cannot decode to them): the vertex codec (v1,
/// the smaller) spends a header byte, `stride / 4` control bytes per block of up to 256
/// vertices and a tail of `stride + stride / 4` bytes (at least 24); the index codec a header
/// byte, a code byte per triangle and a 16-byte tail; the index sequence codec a header byte, a
/// byte per index and a 4-byte tail (`meshopt_decodeIndexBuffer`, `_Sequence`).
fn check_stream(
    mode: &str,
    filter: &str,
    count: u64,
    stride: u64,
    length: u64,
) -> std::result::Result<(), String> {
    let smallest = match mode {
        "ATTRIBUTES" => {
            if stride == 0 || stride % 4 != 0 || stride > 256 {
                return Err(format!(
                    "ATTRIBUTES byteStride {stride} is not a multiple of 4 from 4 to 256"
                ));
            }
            let blocks = count.div_ceil(vertex_block(stride));
            let tail = (stride + stride / 4).max(24);
            1 + blocks.saturating_mul(stride / 4) + tail
        }
        "TRIANGLES" | "INDICES" => {
            if stride != 2 && stride != 4 {
                return Err(format!("{mode} byteStride {stride} is not 2 or 4"));
            }
            if filter != "NONE" {
                return Err(format!("{mode} streams take no filter ({filter})"));
            }
            if mode == "TRIANGLES" {
                if count % 3 != 0 {
                    return Err(format!(
                        "a TRIANGLES stream of {count} indices is not whole triangles"
                    ));
                }
                1 + count / 3 + 16
            } else {
                1 + count + 4
            }
        }
        _ => return Err(format!("unknown mode '{mode}'")),
    };
    if length < smallest {
        return Err(format!(
            "{count} elements of {stride} bytes cannot come from {length} compressed bytes (the {mode} codec needs at least {smallest})"
        ));
    }
    Ok(())
}

/// The most bytes all compressed views of a file may decode to together, for `real` bytes of
/// buffers: what meshoptimizer's best ratio (1024x, an all-zero vertex stream) makes of them,
/// and at most `most_bytes`. Views that share one stream count it each time they decode it.
fn decoded_budget(real: u64, most_bytes: u64) -> u64 {
    real.saturating_mul(1024)
        .saturating_add(64 << 10)
        .min(most_bytes)
}

/// Decodes every compressed bufferView of `json` into a new entry of `buffers` (and of the
/// document's `buffers`), points the view at it and removes the extension from the view and the
/// document. All views together decode to at most [`decoded_budget`] of `most_bytes`, checked
/// before each view allocates. Returns what was compressed, if anything was.
pub(super) fn decompress(
    path: &Path,
    json: &mut Value,
    buffers: &mut Vec<Vec<u8>>,
    most_bytes: u64,
) -> Result<Option<Compression>> {
    let mut compression = Compression {
        file_buffers: buffers.len(),
        views: Vec::new(),
    };
    let real: u64 = buffers.iter().map(|b| b.len() as u64).sum();
    let budget = decoded_budget(real, most_bytes);
    let mut decoded_total = 0u64;
    let view_count = json["bufferViews"].as_array().map_or(0, Vec::len);
    for v in 0..view_count {
        let Some(&name) = NAMES
            .iter()
            .find(|&&name| json["bufferViews"][v]["extensions"].get(name).is_some())
        else {
            continue;
        };
        let what = format!("bufferViews[{v}] ({name})");
        let bad = |why: &str| Error::format(path, format!("{what}: {why}"));
        let ext = &json["bufferViews"][v]["extensions"][name];
        let number = |key: &str| ext[key].as_u64();
        let (Some(buffer), Some(length), Some(stride), Some(count)) = (
            number("buffer"),
            number("byteLength"),
            number("byteStride"),
            number("count"),
        ) else {
            return Err(bad("buffer, byteLength, byteStride and count are required"));
        };
        let offset = number("byteOffset").unwrap_or(0);
        let mode = ext["mode"].as_str().unwrap_or("").to_string();
        let filter = ext["filter"].as_str().unwrap_or("NONE").to_string();
        check_stream(&mode, &filter, count, stride, length).map_err(|why| bad(&why))?;
        let decoded_bytes = count
            .checked_mul(stride)
            .filter(|&n| decoded_total.checked_add(n).is_some_and(|t| t <= budget))
            .ok_or_else(|| {
                bad(&format!(
                    "{count} elements of {stride} bytes would take the decoded views past {} MiB, \
                     the most {} MiB of buffers can decode to",
                    budget.div_ceil(1 << 20),
                    real.div_ceil(1 << 20)
                ))
            })?;
        decoded_total += decoded_bytes;
        tbn::ensure_memory(
            decoded_bytes as usize,
            &format!("{}: decoding {what}", path.display()),
        )?;
        let encoded = buffers
            .get(buffer as usize)
            .and_then(|b| b.get(offset as usize..offset.checked_add(length)? as usize))
            .ok_or_else(|| {
                bad(&format!(
                    "bytes {offset}..+{length} lie outside buffer {buffer}"
                ))
            })?;
        let version = if mode == "ATTRIBUTES" {
            meshopt::decode_vertex_version(encoded)
        } else {
            meshopt::decode_index_version(encoded)
        };
        let mut decoded =
            decode(encoded, &mode, count as usize, stride as usize).ok_or_else(|| {
                bad(&format!(
                    "the {mode} stream (stride {stride}) does not decode"
                ))
            })?;
        let filtered = (filter != "NONE").then(|| decoded.clone());
        if mode == "ATTRIBUTES" {
            unfilter(&mut decoded, &filter, stride as usize).ok_or_else(|| {
                bad(&format!(
                    "filter {filter} does not apply to stride {stride}"
                ))
            })?;
        }
        let view = &mut json["bufferViews"][v];
        if get(view, "byteLength").is_some_and(|declared| declared != decoded.len() as u64) {
            return Err(bad("the decoded stream is not the view's byteLength"));
        }
        buffers.push(decoded);
        let index = buffers.len() - 1;
        view["buffer"] = index.into();
        view["byteOffset"] = 0.into();
        view["byteLength"] = buffers[index].len().into();
        if let Some(extensions) = view["extensions"].as_object_mut() {
            extensions.remove(name);
            if extensions.is_empty() {
                view.as_object_mut().map(|o| o.remove("extensions"));
            }
        }
        if let Some(list) = json.get_mut("buffers").and_then(Value::as_array_mut) {
            list.push(serde_json::json!({ "byteLength": buffers[index].len() }));
        }
        compression.views.resize(view_count, None);
        compression.views[v] = Some(Stream {
            extension: name,
            buffer: buffer as usize,
            offset: offset as usize,
            length: length as usize,
            count: count as usize,
            stride: stride as usize,
            mode,
            filter,
            version: version.unwrap_or(0),
            filtered,
        });
    }
    // (`get_mut`, not indexing: serde_json's `IndexMut` would add the key as null.)
    for key in ["extensionsUsed", "extensionsRequired"] {
        if let Some(list) = json.get_mut(key).and_then(Value::as_array_mut) {
            list.retain(|e| !e.as_str().is_some_and(|e| NAMES.contains(&e)));
            if list.is_empty() {
                json.as_object_mut().map(|o| o.shift_remove(key));
            }
        }
    }
    Ok((!compression.views.is_empty()).then_some(compression))
}

fn get(value: &Value, key: &str) -> Option<u64> {
    value[key].as_u64()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_meshoptimizer_would_assert_on_are_refused_before_the_call() {
        for (mode, filter, count, stride) in [
            ("TRIANGLES", "NONE", 4, 4),
            ("TRIANGLES", "NONE", 3, 3),
            ("INDICES", "NONE", 3, 8),
            ("INDICES", "OCTAHEDRAL", 3, 4),
            ("ATTRIBUTES", "NONE", 3, 6),
            ("ATTRIBUTES", "NONE", 3, 260),
            ("ATTRIBUTES", "NONE", 3, 0),
            ("OTHER", "NONE", 3, 4),
        ] {
            assert!(
                check_stream(mode, filter, count, stride, 1 << 20).is_err(),
                "{mode} {count} {stride}"
            );
        }
    }

    #[test]
    fn the_floor_is_the_codecs_own() {
        // 128 MiB of zeros in 4-byte elements: 131072 blocks of 256, a control byte each.
        let count = 32 << 20;
        let smallest = 1 + (count / 256) + 24;
        assert!(check_stream("ATTRIBUTES", "NONE", count, 4, smallest).is_ok());
        assert!(check_stream("ATTRIBUTES", "NONE", count, 4, smallest - 1).is_err());
        assert!(check_stream("TRIANGLES", "NONE", 3000, 4, 1 + 1000 + 16).is_ok());
        assert!(check_stream("TRIANGLES", "NONE", 3000, 4, 1000 + 16).is_err());
        assert_eq!(decoded_budget(65 << 10, 4 << 30), (65 << 20) + (64 << 10));
    }

    /// A real meshoptimizer encoding of all-zero attributes (about 1000x) decodes, and a
    /// truncated one is refused by the decoder itself, not by an assertion.
    #[test]
    fn an_all_zero_stream_decodes_at_the_codecs_best_ratio() {
        let zeros = vec![[0u8; 4]; 1 << 20];
        let encoded = meshopt::encode_vertex_buffer(&zeros).unwrap();
        assert!(
            encoded.len() * 900 < zeros.len() * 4,
            "{} bytes",
            encoded.len()
        );
        check_stream("ATTRIBUTES", "NONE", 1 << 20, 4, encoded.len() as u64).unwrap();
        let decoded = decode(&encoded, "ATTRIBUTES", 1 << 20, 4).unwrap();
        assert_eq!(decoded.len(), 4 << 20);
        assert!(decoded.iter().all(|&b| b == 0));
        assert!(decode(&encoded[..encoded.len() / 2], "ATTRIBUTES", 1 << 20, 4).is_none());
    }
}
