//! EXT_meshopt_compression and KHR_meshopt_compression, decoded with meshoptimizer's own decoder
//! (the `meshopt` crate): every compressed bufferView becomes a plain one over a buffer of its
//! own, filters undone, and the extension leaves the document. The output is written
//! uncompressed (tbn re-splits vertices, so the encoded streams could not be kept).

use serde_json::Value;
use std::path::Path;
use tbn::error::{Error, Result};

/// The extension names, the older first.
pub(super) const NAMES: [&str; 2] = ["EXT_meshopt_compression", "KHR_meshopt_compression"];

/// Whether `buffer` is a meshopt fallback buffer (no data of its own: the compressed views
/// stand in for it).
pub(super) fn is_fallback(buffer: &Value) -> bool {
    NAMES
        .iter()
        .any(|name| buffer["extensions"][name]["fallback"].as_bool() == Some(true))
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

/// Decodes one compressed view's stream (`mode`, `count` elements of `stride` bytes).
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

/// Decodes every compressed bufferView of `json` into a new entry of `buffers` (and of the
/// document's `buffers`), points the view at it and removes the extension from the view and the
/// document. `most_bytes` caps one decoded view. Returns the extension names that were used.
pub(super) fn decompress(
    path: &Path,
    json: &mut Value,
    buffers: &mut Vec<Vec<u8>>,
    most_bytes: u64,
) -> Result<Vec<&'static str>> {
    let mut used = Vec::new();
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
        let decoded_bytes = count
            .checked_mul(stride)
            .filter(|&n| n <= most_bytes)
            .ok_or_else(|| {
                bad(&format!(
                    "{count} elements of {stride} bytes exceed the limits"
                ))
            })?;
        // meshoptimizer's codecs shrink data by well under 256x (a 2-bit header per 16 bytes is
        // their floor), so a stream claiming more is refused before its output is allocated.
        if decoded_bytes > (64 << 20) + 256 * length {
            return Err(bad(&format!(
                "{count} elements of {stride} bytes cannot come from {length} compressed bytes"
            )));
        }
        tbn::memory::ensure_memory(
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
        let mut decoded =
            decode(encoded, &mode, count as usize, stride as usize).ok_or_else(|| {
                bad(&format!(
                    "the {mode} stream (stride {stride}) does not decode"
                ))
            })?;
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
        if !used.contains(&name) {
            used.push(name);
        }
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
    Ok(used)
}

fn get(value: &Value, key: &str) -> Option<u64> {
    value[key].as_u64()
}
