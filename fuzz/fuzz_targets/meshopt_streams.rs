//! Hostile EXT_meshopt_compression streams through the glTF loader: the input is
//! `[mode, filter, count (u32 LE), byteStride, 0]` then the compressed bytes, wrapped in a GLB
//! whose one compressed view decodes them (as the primitive's indices for TRIANGLES and
//! INDICES, its POSITION otherwise). Nothing may reach meshoptimizer's assertions (an abort),
//! and no size may be allocated that the codec could not produce from the bytes.
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    if data.len() < 8 {
        return;
    }
    let mode = ["ATTRIBUTES", "TRIANGLES", "INDICES"][data[0] as usize % 3];
    let filter = ["NONE", "OCTAHEDRAL", "QUATERNION", "EXPONENTIAL", "COLOR"][data[1] as usize % 5];
    let count = u32::from_le_bytes([data[2], data[3], data[4], data[5]]) % (1 << 22);
    let stride = data[6] as u64;
    let stream = &data[8..];
    let mut bin = stream.to_vec();
    while bin.len() % 4 != 0 {
        bin.push(0);
    }
    let decoded = count as u64 * stride;
    let (component, kind) = match (mode, stride) {
        ("ATTRIBUTES", 12) => (5126, "VEC3"),
        ("ATTRIBUTES", _) => (5121, "VEC4"),
        (_, 2) => (5123, "SCALAR"),
        _ => (5125, "SCALAR"),
    };
    let attribute = mode == "ATTRIBUTES";
    let json = serde_json::json!({
        "asset": { "version": "2.0" },
        "extensionsUsed": ["EXT_meshopt_compression", "KHR_mesh_quantization"],
        "extensionsRequired": ["EXT_meshopt_compression"],
        "meshes": [{ "primitives": [{ "attributes": { "POSITION": if attribute { 0 } else { 1 } },
                                      "indices": if attribute { serde_json::Value::Null } else { 0.into() } }] }],
        "buffers": [
            { "byteLength": stream.len() },
            { "byteLength": decoded, "extensions": { "EXT_meshopt_compression": { "fallback": true } } }
        ],
        "bufferViews": [{
            "buffer": 1, "byteLength": decoded, "byteStride": if attribute { stride.into() } else { serde_json::Value::Null },
            "extensions": { "EXT_meshopt_compression": {
                "buffer": 0, "byteLength": stream.len(), "byteStride": stride, "count": count,
                "mode": mode, "filter": filter } }
        }],
        "accessors": [
            { "bufferView": 0, "componentType": component, "count": count, "type": kind },
            { "componentType": 5126, "count": 3, "type": "VEC3", "min": [0, 0, 0], "max": [0, 0, 0] }
        ]
    });
    let mut text = serde_json::to_vec(&json).unwrap();
    while text.len() % 4 != 0 {
        text.push(b' ');
    }
    let mut glb = Vec::new();
    glb.extend(b"glTF");
    glb.extend(2u32.to_le_bytes());
    glb.extend(((12 + 8 + text.len() + 8 + bin.len()) as u32).to_le_bytes());
    glb.extend((text.len() as u32).to_le_bytes());
    glb.extend(b"JSON");
    glb.extend(&text);
    glb.extend((bin.len() as u32).to_le_bytes());
    glb.extend(b"BIN\0");
    glb.extend(&bin);
    let limits = tbn_formats::Limits { max_file_bytes: 64 << 20, max_elements: 1 << 22, max_json_bytes: 1 << 20 };
    let _ = tbn_formats::load_bytes(Path::new("/nonexistent-tbn-fuzz/fuzz.glb"), &glb, &limits);
});
