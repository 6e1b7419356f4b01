//! The real `tbn` binary against hostile EXT_meshopt_compression streams: every precondition
//! meshoptimizer's C++ decoders assert is checked before the call (an assertion would abort the
//! process), decoded sizes come from the codecs' own bounds, and all views of a file together
//! decode to at most what its bytes can make. Each case generates its own file from
//! meshoptimizer's encoder.

mod fixtures;

use fixtures::*;
use serde_json::{json, Value};
use std::path::Path;
use std::process::Output;

/// One compressed view: the encoded bytes, then the extension's count, byteStride and mode.
struct Stream {
    encoded: Vec<u8>,
    count: usize,
    stride: usize,
    mode: &'static str,
}

/// The triangle glTF with `streams` as EXT_meshopt_compression views over one data-uri buffer
/// (each stream's bytes stored once; `shared` views all point at the first stream's bytes),
/// decoding into a fallback buffer. With `indices`, the primitive's indices read the first view.
fn with_streams(streams: &[Stream], shared: usize, indices: bool) -> Value {
    use base64::Engine as _;
    let mut gltf = triangle_gltf();
    let mut blob = Vec::new();
    let mut at = Vec::new();
    for stream in streams {
        while blob.len() % 4 != 0 {
            blob.push(0);
        }
        at.push(blob.len());
        blob.extend_from_slice(&stream.encoded);
    }
    let compressed = gltf["buffers"].as_array().unwrap().len();
    let decoded_length: usize = streams.iter().map(|s| s.count * s.stride).sum::<usize>()
        + shared * streams[0].count * streams[0].stride;
    gltf["buffers"].as_array_mut().unwrap().extend([
        json!({ "byteLength": blob.len(), "uri": format!("data:application/octet-stream;base64,{}",
            base64::engine::general_purpose::STANDARD.encode(&blob)) }),
        json!({ "byteLength": decoded_length, "extensions": { "EXT_meshopt_compression": { "fallback": true } } }),
    ]);
    let mut offset = 0;
    let views: Vec<(usize, &Stream)> = streams
        .iter()
        .enumerate()
        .chain((0..shared).map(|_| (0, &streams[0])))
        .collect();
    let first_view = gltf["bufferViews"].as_array().unwrap().len();
    for (k, stream) in views {
        let length = stream.count * stream.stride;
        let mut view = json!({
            "buffer": compressed + 1, "byteOffset": offset, "byteLength": length,
            "extensions": { "EXT_meshopt_compression": {
                "buffer": compressed, "byteOffset": at[k], "byteLength": stream.encoded.len(),
                "byteStride": stream.stride, "count": stream.count, "mode": stream.mode } }
        });
        if stream.mode == "ATTRIBUTES" {
            view["byteStride"] = stream.stride.into();
        }
        offset += length;
        gltf["bufferViews"].as_array_mut().unwrap().push(view);
    }
    if indices {
        gltf["accessors"][3]["bufferView"] = first_view.into();
        gltf["accessors"][3]["count"] = streams[0].count.into();
    }
    gltf["extensionsUsed"] = json!(["EXT_meshopt_compression"]);
    gltf["extensionsRequired"] = json!(["EXT_meshopt_compression"]);
    gltf
}

/// `count` 4-byte zeros as meshoptimizer's vertex codec encodes them (its best ratio).
fn zeros(count: usize) -> Stream {
    Stream {
        encoded: meshopt::encode_vertex_buffer(&vec![[0u8; 4]; count]).unwrap(),
        count,
        stride: 4,
        mode: "ATTRIBUTES",
    }
}

fn run_on(dir: &Path, gltf: &Value) -> Output {
    std::fs::write(dir.join("in.gltf"), serde_json::to_vec(gltf).unwrap()).unwrap();
    tbn_in(dir, &["in.gltf", "out.glb", "--backend", "cpu"])
}

#[test]
fn a_triangles_stream_that_is_not_whole_triangles_is_refused_not_an_abort() {
    let dir = tempfile::tempdir().unwrap();
    // A real encoding of six indices, declared as four: meshoptimizer asserts count % 3 == 0.
    let encoded = meshopt::encode_index_buffer(&[0u32, 1, 2, 2, 1, 0], 3).unwrap();
    let gltf = with_streams(
        &[Stream {
            encoded,
            count: 4,
            stride: 4,
            mode: "TRIANGLES",
        }],
        0,
        true,
    );
    let out = run_on(dir.path(), &gltf);
    assert_refused(
        &out,
        "a TRIANGLES stream of 4 indices is not whole triangles",
    );
    assert!(!dir.path().join("out.glb").exists());
}

#[test]
fn strides_and_filters_the_decoders_assert_on_are_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    // (meshoptimizer's encoder asserts on this stride too: any bytes will do, the decoder must
    // never see them.)
    let encoded = vec![0xa1; 256];
    let gltf = with_streams(
        &[Stream {
            encoded,
            count: 16,
            stride: 6,
            mode: "ATTRIBUTES",
        }],
        0,
        false,
    );
    assert_refused(
        &run_on(dir.path(), &gltf),
        "ATTRIBUTES byteStride 6 is not a multiple of 4",
    );
    let encoded = meshopt::encode_index_sequence(&[0u32, 1, 2], 3).unwrap();
    let gltf = with_streams(
        &[Stream {
            encoded,
            count: 3,
            stride: 8,
            mode: "INDICES",
        }],
        0,
        false,
    );
    assert_refused(
        &run_on(dir.path(), &gltf),
        "INDICES byteStride 8 is not 2 or 4",
    );
}

/// 300 views decoding 64 MiB each from one shared 65 KB stream: refused by the budget before
/// the second allocates (it took 11.6 GB before).
#[test]
fn views_sharing_one_stream_cannot_decode_past_what_the_file_can_hold() {
    let dir = tempfile::tempdir().unwrap();
    let gltf = with_streams(&[zeros(16 << 20)], 299, false); // 64 MiB each
    let out = run_on(dir.path(), &gltf);
    assert_refused(&out, "would take the decoded views past");
}

/// 128 MiB of zeros that meshoptimizer encodes in about 131 KB (1018x): decoded, since the
/// bound is the codec's (it was refused by an assumed 256x).
#[test]
fn a_valid_stream_at_the_codecs_best_ratio_decodes() {
    let dir = tempfile::tempdir().unwrap();
    let stream = zeros(32 << 20);
    assert!(
        stream.encoded.len() * 1000 < 4 * stream.count,
        "{} bytes",
        stream.encoded.len()
    );
    let gltf = with_streams(&[stream], 0, false);
    let out = run_on(dir.path(), &gltf);
    assert!(out.status.success(), "{}", stderr(&out));
}
