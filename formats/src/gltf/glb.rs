//! The GLB container: its 12-byte header and the JSON and BIN chunks.

use crate::error::{Error, Result};
use std::ops::Range;
use std::path::Path;

pub(super) const GLB_MAGIC: &[u8; 4] = b"glTF";

const CHUNK_JSON: u32 = 0x4E4F_534A;

const CHUNK_BIN: u32 = 0x004E_4942;

/// Splits a GLB into its JSON and BIN chunks (byte ranges of the file), checking every length
/// against the file.
pub(super) fn parse_glb(path: &Path, bytes: &[u8]) -> Result<(Range<usize>, Option<Range<usize>>)> {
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

/// Pads `json` (spaces) and `bin` (zeros) to 4 bytes and returns the GLB header (12 bytes),
/// the JSON chunk header (8) and the BIN chunk header (8) for them, or `None` when the file
/// would not fit the format's 32-bit length. The file is header, `json`, BIN header, `bin`
/// (the last two only when `bin` is not empty).
pub(super) fn glb_header(json: &mut Vec<u8>, bin: &mut Vec<u8>) -> Option<[u8; 28]> {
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
