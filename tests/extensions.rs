//! glTF as newer pipelines write it: extensions that relax a core object load (tbn checks only
//! what it reads and carries the rest through), and the output keeps them, validator-clean.

mod fixtures;

use fixtures::{assert_valid, corner_elements, tbn_in, triangle_gltf};
use serde_json::{json, Value};

#[test]
fn an_animation_pointer_channel_without_a_node_loads_and_is_carried_through() {
    let dir = tempfile::tempdir().unwrap();
    let mut doc = triangle_gltf();
    // A keyframe input (times) and output (a base colour factor), in a second buffer.
    let times: [f32; 2] = [0.0, 1.0];
    let colours: [f32; 8] = [1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 1.0];
    let mut bytes: Vec<u8> = bytemuck::cast_slice(&times).to_vec();
    bytes.extend_from_slice(bytemuck::cast_slice(&colours));
    use base64::Engine as _;
    doc["buffers"].as_array_mut().unwrap().push(json!({
        "byteLength": bytes.len(),
        "uri": format!("data:application/octet-stream;base64,{}", base64::engine::general_purpose::STANDARD.encode(&bytes)),
    }));
    doc["bufferViews"].as_array_mut().unwrap().extend([
        json!({ "buffer": 1, "byteOffset": 0, "byteLength": 8 }),
        json!({ "buffer": 1, "byteOffset": 8, "byteLength": 32 }),
    ]);
    doc["accessors"].as_array_mut().unwrap().extend([
        json!({ "bufferView": 4, "componentType": 5126, "count": 2, "type": "SCALAR", "min": [0.0], "max": [1.0] }),
        json!({ "bufferView": 5, "componentType": 5126, "count": 2, "type": "VEC4" }),
    ]);
    doc["materials"] = json!([{ "pbrMetallicRoughness": { "baseColorFactor": [1, 1, 1, 1] } }]);
    doc["meshes"][0]["primitives"][0]["material"] = 0.into();
    doc["extensionsUsed"] = json!(["KHR_animation_pointer"]);
    let animation = json!({
        "channels": [{
            "sampler": 0,
            "target": {
                "path": "pointer",
                "extensions": { "KHR_animation_pointer": { "pointer": "/materials/0/pbrMetallicRoughness/baseColorFactor" } }
            }
        }],
        "samplers": [{ "input": 4, "output": 5, "interpolation": "LINEAR" }]
    });
    doc["animations"] = json!([animation]);
    std::fs::write(
        dir.path().join("in.gltf"),
        serde_json::to_vec(&doc).unwrap(),
    )
    .unwrap();
    let out = tbn_in(dir.path(), &["in.gltf", "out.gltf", "--backend", "cpu"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let written: Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("out.gltf")).unwrap()).unwrap();
    let channel = &written["animations"][0]["channels"][0];
    assert_eq!(channel["target"], animation["channels"][0]["target"]);
    assert!(written["meshes"][0]["primitives"][0]["attributes"]["TANGENT"].is_u64());
    // The keyframes still read as they did.
    let sampler = &written["animations"][0]["samplers"][0];
    let output = &written["accessors"][sampler["output"].as_u64().unwrap() as usize];
    assert_eq!(
        (output["type"].as_str(), output["count"].as_u64()),
        (Some("VEC4"), Some(2))
    );
    assert_valid(&[dir.path().join("out.gltf")]);
}

#[test]
fn a_data_uri_image_moves_into_the_binary_chunk() {
    let dir = tempfile::tempdir().unwrap();
    let mut doc = triangle_gltf();
    let mut png_bytes = Vec::new();
    {
        let mut encoder = png::Encoder::new(&mut png_bytes, 2, 2);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        encoder
            .write_header()
            .unwrap()
            .write_image_data(&[128u8; 12])
            .unwrap();
    }
    use base64::Engine as _;
    let uri = format!(
        "data:image/png;base64,{}",
        base64::engine::general_purpose::STANDARD.encode(&png_bytes)
    );
    doc["images"] = json!([{ "uri": uri }]);
    doc["textures"] = json!([{ "source": 0 }]);
    doc["materials"] = json!([{ "normalTexture": { "index": 0 } }]);
    doc["meshes"][0]["primitives"][0]["material"] = 0.into();
    std::fs::write(
        dir.path().join("in.gltf"),
        serde_json::to_vec(&doc).unwrap(),
    )
    .unwrap();
    let out = tbn_in(dir.path(), &["in.gltf", "out.glb", "--backend", "cpu"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let gltf::Gltf { document, blob } =
        gltf::Gltf::from_slice(&std::fs::read(dir.path().join("out.glb")).unwrap()).unwrap();
    let image = document.images().next().unwrap();
    let gltf::image::Source::View { view, mime_type } = image.source() else {
        panic!("the image is still a uri");
    };
    assert_eq!(mime_type, "image/png");
    let blob = blob.unwrap();
    assert_eq!(
        &blob[view.offset()..view.offset() + view.length()],
        &png_bytes[..]
    );
    for (file, errors, messages) in fixtures::validate(&[dir.path().join("out.glb")])
        .into_iter()
        .flatten()
    {
        assert_eq!(errors, 0, "{file}: {messages:?}");
        assert!(
            !messages.iter().any(|m| m.contains("DATA_URI_GLB")),
            "{messages:?}"
        );
    }
}

/// Appends `bytes` to `blob` (4-byte aligned) and returns its offset.
fn append(blob: &mut Vec<u8>, bytes: &[u8]) -> usize {
    while blob.len() % 4 != 0 {
        blob.push(0);
    }
    blob.extend_from_slice(bytes);
    blob.len() - bytes.len()
}

/// A data-URI buffer entry.
fn data_buffer(bytes: &[u8]) -> Value {
    use base64::Engine as _;
    json!({
        "byteLength": bytes.len(),
        "uri": format!("data:application/octet-stream;base64,{}", base64::engine::general_purpose::STANDARD.encode(bytes)),
    })
}

#[test]
fn meshopt_compressed_files_decode_with_each_filter_and_match_the_same_file_uncompressed() {
    let dir = tempfile::tempdir().unwrap();
    let mesh = tbn::generate::mirrored_torus(24, 12);
    let v = mesh.vertex_count();
    let normals = tbn::normals::input_normals(&mesh).into_owned();
    let uvs = tbn_formats::flip_v(&mesh.uvs); // glTF's v-down
                                              // Each stream as meshoptimizer's encoder and filters would leave it.
    let oct: Vec<[i16; 4]> = meshopt::encode_filter_oct(
        &normals
            .iter()
            .map(|n| [n[0], n[1], n[2], 0.0])
            .collect::<Vec<_>>(),
        16,
    );
    let exp: Vec<[u32; 2]> = meshopt::encode_filter_exp(&uvs, 15, meshopt::EncodeExpMode::Separate);
    let rotations: Vec<[f32; 4]> = (0..v)
        .map(|i| {
            let a = i as f32 * 0.1;
            [0.0, (a / 2.0).sin(), 0.0, (a / 2.0).cos()]
        })
        .collect();
    let quat: Vec<[i16; 4]> = meshopt::encode_filter_quat(&rotations, 12);
    // (name, element bytes, stride, mode, filter, accessor)
    let streams: Vec<(Vec<u8>, usize, &str, &str, Value)> = vec![
        (
            bytemuck::cast_slice(&mesh.positions).to_vec(),
            12,
            "ATTRIBUTES",
            "NONE",
            json!({ "componentType": 5126, "type": "VEC3", "min": [-2, -2, -2], "max": [2, 2, 2] }),
        ),
        (
            bytemuck::cast_slice(&oct).to_vec(),
            8,
            "ATTRIBUTES",
            "OCTAHEDRAL",
            json!({ "componentType": 5122, "type": "VEC3", "normalized": true }),
        ),
        (
            bytemuck::cast_slice(&exp).to_vec(),
            8,
            "ATTRIBUTES",
            "EXPONENTIAL",
            json!({ "componentType": 5126, "type": "VEC2" }),
        ),
        (
            bytemuck::cast_slice(&quat).to_vec(),
            8,
            "ATTRIBUTES",
            "QUATERNION",
            json!({ "componentType": 5122, "type": "VEC4", "normalized": true }),
        ),
        (
            bytemuck::cast_slice(&mesh.indices).to_vec(),
            4,
            "TRIANGLES",
            "NONE",
            json!({ "componentType": 5125, "type": "SCALAR" }),
        ),
    ];
    let mut compressed = Vec::new();
    let mut plain = Vec::new();
    let (mut views, mut accessors) = (Vec::new(), Vec::new());
    for (k, (bytes, stride, mode, filter, accessor)) in streams.iter().enumerate() {
        let count = bytes.len() / stride;
        let encoded = if *mode == "TRIANGLES" {
            meshopt::encode_index_buffer(&mesh.indices, v).unwrap()
        } else {
            // The encoder takes elements of the stream's stride.
            let elements: Vec<[u8; 4]> = bytemuck::pod_collect_to_vec(bytes);
            match stride {
                12 => meshopt::encode_vertex_buffer(
                    &elements
                        .chunks_exact(3)
                        .map(|c| [c[0], c[1], c[2]])
                        .collect::<Vec<_>>(),
                ),
                _ => meshopt::encode_vertex_buffer(
                    &elements
                        .chunks_exact(2)
                        .map(|c| [c[0], c[1]])
                        .collect::<Vec<_>>(),
                ),
            }
            .unwrap()
        };
        let at = append(&mut compressed, &encoded);
        let plain_at = append(&mut plain, bytes);
        let mut view = json!({
            "buffer": 1, "byteOffset": plain_at, "byteLength": bytes.len(),
            "extensions": { "EXT_meshopt_compression": {
                "buffer": 0, "byteOffset": at, "byteLength": encoded.len(), "byteStride": stride,
                "count": count, "mode": mode, "filter": filter } }
        });
        if *mode == "ATTRIBUTES" {
            view["byteStride"] = (*stride).into();
        } else {
            view["extensions"]["EXT_meshopt_compression"]
                .as_object_mut()
                .unwrap()
                .remove("filter");
        }
        views.push(view);
        let mut accessor = accessor.clone();
        accessor["bufferView"] = k.into();
        accessor["count"] = count.into();
        accessors.push(accessor);
    }
    let mut doc = json!({
        "asset": { "version": "2.0" },
        "extensionsUsed": ["EXT_meshopt_compression", "KHR_mesh_quantization"],
        "extensionsRequired": ["EXT_meshopt_compression", "KHR_mesh_quantization"],
        "scenes": [{ "nodes": [0] }], "nodes": [{ "mesh": 0 }],
        "meshes": [{ "primitives": [{ "attributes": { "POSITION": 0, "NORMAL": 1, "TEXCOORD_0": 2, "_ROTATION": 3 }, "indices": 4 }] }],
        "buffers": [
            data_buffer(&compressed),
            { "byteLength": plain.len(), "extensions": { "EXT_meshopt_compression": { "fallback": true } } }
        ],
        "bufferViews": views,
        "accessors": accessors,
    });
    std::fs::write(
        dir.path().join("packed.gltf"),
        serde_json::to_vec(&doc).unwrap(),
    )
    .unwrap();
    // The same file decoded by hand (meshopt's decoders undo the filters), no extension.
    let mut decoded_streams = Vec::new();
    for (k, view) in doc["bufferViews"].as_array().unwrap().iter().enumerate() {
        let (bytes, stride, mode, filter, _) = &streams[k];
        let mut decoded = bytes.clone();
        match (*filter, *stride) {
            ("OCTAHEDRAL", _) => {
                let mut d: Vec<[i16; 4]> = bytemuck::pod_collect_to_vec(bytes);
                meshopt::decode_filter_oct(&mut d);
                decoded = bytemuck::cast_slice(&d).to_vec();
            }
            ("EXPONENTIAL", _) => {
                let mut d: Vec<[u32; 2]> = bytemuck::pod_collect_to_vec(bytes);
                meshopt::decode_filter_exp(&mut d);
                decoded = bytemuck::cast_slice(&d).to_vec();
            }
            ("QUATERNION", _) => {
                let mut d: Vec<[i16; 4]> = bytemuck::pod_collect_to_vec(bytes);
                meshopt::decode_filter_quat(&mut d);
                decoded = bytemuck::cast_slice(&d).to_vec();
            }
            _ => {}
        }
        let _ = (view, mode);
        decoded_streams.push(decoded);
    }
    let mut unpacked_blob = Vec::new();
    for (k, decoded) in decoded_streams.iter().enumerate() {
        let at = append(&mut unpacked_blob, decoded);
        let view = &mut doc["bufferViews"][k];
        view.as_object_mut().unwrap().remove("extensions");
        view["buffer"] = 0.into();
        view["byteOffset"] = at.into();
    }
    doc["buffers"] = json!([data_buffer(&unpacked_blob)]);
    doc["extensionsUsed"] = json!(["KHR_mesh_quantization"]);
    doc["extensionsRequired"] = json!(["KHR_mesh_quantization"]);
    std::fs::write(
        dir.path().join("unpacked.gltf"),
        serde_json::to_vec(&doc).unwrap(),
    )
    .unwrap();

    for (input, output, options) in [
        ("packed", "packed", &[][..]),
        ("packed", "packed-plain", &["--uncompressed"][..]),
        ("unpacked", "unpacked", &[][..]),
    ] {
        let (input, output) = (format!("{input}.gltf"), format!("{output}.glb"));
        let mut args = vec![input.as_str(), output.as_str(), "--backend", "cpu"];
        args.extend_from_slice(options);
        let out = tbn_in(dir.path(), &args);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{output}: {stderr}");
    }
    // Written compressed as it came, each stream with its filter; TANGENT and the indices too.
    let json = fixtures::glb_json(&dir.path().join("packed.glb"));
    let attributes = &json["meshes"][0]["primitives"][0]["attributes"];
    for (semantic, filter) in [
        ("POSITION", None),
        ("NORMAL", Some("OCTAHEDRAL")),
        ("TEXCOORD_0", Some("EXPONENTIAL")),
        ("_ROTATION", Some("QUATERNION")),
        ("TANGENT", None),
    ] {
        let view = json["accessors"][attributes[semantic].as_u64().unwrap() as usize]["bufferView"]
            .as_u64()
            .unwrap();
        let stream = &json["bufferViews"][view as usize]["extensions"]["EXT_meshopt_compression"];
        assert_eq!(stream["mode"], "ATTRIBUTES", "{semantic}: {stream}");
        assert_eq!(stream["filter"].as_str(), filter, "{semantic}: {stream}");
    }
    assert_eq!(
        fixtures::corner_elements(&dir.path().join("packed.glb")),
        fixtures::corner_elements(&dir.path().join("unpacked.glb")),
        "compressed output decodes to the uncompressed one"
    );
    let read = |name: &str| {
        let gltf::Gltf { document, blob } = gltf::Gltf::from_slice_without_validation(
            &std::fs::read(dir.path().join(name)).unwrap(),
        )
        .unwrap();
        assert!(
            document.extensions_used().all(|e| !e.contains("meshopt")),
            "{name}"
        );
        let buffers = gltf::import_buffers(&document, None, blob).unwrap();
        let primitive = document
            .meshes()
            .next()
            .unwrap()
            .primitives()
            .next()
            .unwrap();
        let reader = primitive.reader(|b| Some(&buffers[b.index()]));
        let tangents: Vec<[f32; 4]> = reader.read_tangents().unwrap().collect();
        let rotation = primitive
            .get(&gltf::Semantic::Extras("ROTATION".into()))
            .unwrap();
        let view = rotation.view().unwrap();
        let start = view.offset() + rotation.offset();
        let rotation_bytes =
            buffers[view.buffer().index()][start..start + 8 * rotation.count()].to_vec();
        (tangents, rotation_bytes)
    };
    let (packed, packed_rotations) = read("packed-plain.glb");
    let (unpacked, unpacked_rotations) = read("unpacked.glb");
    assert_eq!(
        packed, unpacked,
        "the same tangents as the file decoded first"
    );
    assert_eq!(
        packed_rotations, unpacked_rotations,
        "a carried attribute decoded as meshopt does"
    );
    fixtures::assert_valid(&[
        dir.path().join("packed.glb"),
        dir.path().join("packed-plain.glb"),
    ]);
}

#[test]
fn sparse_and_zero_filled_accessors_stay_sparse_across_a_split() {
    let dir = tempfile::tempdir().unwrap();
    // A quad whose second triangle has mirrored UVs: vertices 0 and 2 split.
    let positions: [f32; 12] = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 1.0, 0.0];
    let normals: [f32; 12] = [0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0];
    let uvs: [f32; 8] = [0.0, 0.0, 1.0, 0.0, 1.0, 1.0, 2.0, 0.0];
    let indices: [u32; 6] = [0, 1, 2, 0, 2, 3];
    let colours: [f32; 16] = [1.0; 16];
    let red: [f32; 4] = [1.0, 0.0, 0.0, 1.0];
    let moved: [f32; 6] = [0.0, 0.0, 0.5, 0.0, 0.0, -0.5];
    let mut blob = Vec::new();
    let views: Vec<usize> = [
        bytemuck::cast_slice::<f32, u8>(&positions),
        bytemuck::cast_slice(&normals),
        bytemuck::cast_slice(&uvs),
        bytemuck::cast_slice(&indices),
        bytemuck::cast_slice(&colours),
        bytemuck::cast_slice(&[2u16, 0]), // colour: sparse index 2 (padded)
        bytemuck::cast_slice(&red),
        bytemuck::cast_slice(&[0u16, 2]), // morph target: sparse indices 0 and 2
        bytemuck::cast_slice(&moved),
    ]
    .iter()
    .map(|bytes| append(&mut blob, bytes))
    .collect();
    let lengths = [48, 48, 32, 24, 64, 2, 16, 4, 24];
    let buffer_views: Vec<Value> = views
        .iter()
        .zip(lengths)
        .map(|(&offset, length)| json!({ "buffer": 0, "byteOffset": offset, "byteLength": length }))
        .collect();
    let doc = json!({
        "asset": { "version": "2.0" },
        "scenes": [{ "nodes": [0] }], "nodes": [{ "mesh": 0 }],
        "meshes": [{
            "primitives": [{
                "attributes": { "POSITION": 0, "NORMAL": 1, "TEXCOORD_0": 2, "COLOR_0": 4, "_WEIGHT": 5 },
                "indices": 3,
                "targets": [{ "POSITION": 6 }]
            }],
            "weights": [0.5]
        }],
        "buffers": [data_buffer(&blob)],
        "bufferViews": buffer_views,
        "accessors": [
            { "bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3", "min": [0, 0, 0], "max": [1, 1, 0] },
            { "bufferView": 1, "componentType": 5126, "count": 4, "type": "VEC3" },
            { "bufferView": 2, "componentType": 5126, "count": 4, "type": "VEC2" },
            { "bufferView": 3, "componentType": 5125, "count": 6, "type": "SCALAR" },
            { "bufferView": 4, "componentType": 5126, "count": 4, "type": "VEC4",
              "sparse": { "count": 1, "indices": { "bufferView": 5, "componentType": 5123 }, "values": { "bufferView": 6 } } },
            { "componentType": 5126, "count": 4, "type": "SCALAR" },
            { "componentType": 5126, "count": 4, "type": "VEC3", "min": [0, 0, -0.5], "max": [0, 0, 0.5],
              "sparse": { "count": 2, "indices": { "bufferView": 7, "componentType": 5123 }, "values": { "bufferView": 8 } } }
        ]
    });
    let input = dir.path().join("in.gltf");
    std::fs::write(&input, serde_json::to_vec(&doc).unwrap()).unwrap();
    assert_valid(std::slice::from_ref(&input));
    for algorithm in ["mikktspace", "lengyel"] {
        let output = dir.path().join(format!("{algorithm}.gltf"));
        let name = output.file_name().unwrap().to_str().unwrap();
        let out = tbn_in(
            dir.path(),
            &[
                "in.gltf",
                name,
                "--backend",
                "cpu",
                "--algorithm",
                algorithm,
            ],
        );
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let written: Value = serde_json::from_slice(&std::fs::read(&output).unwrap()).unwrap();
        let primitive = &written["meshes"][0]["primitives"][0];
        let accessor = |index: &Value| &written["accessors"][index.as_u64().unwrap() as usize];
        assert_eq!(
            accessor(&primitive["attributes"]["POSITION"])["count"],
            6,
            "{algorithm}: split"
        );
        // The colour: its base and one set element, now also set on vertex 2's copy.
        let colour = accessor(&primitive["attributes"]["COLOR_0"]);
        assert!(colour["bufferView"].is_u64(), "{algorithm}: {colour}");
        assert_eq!(colour["sparse"]["count"], 2, "{algorithm}: {colour}");
        // The zero-filled attribute: still no data at all.
        let weight = accessor(&primitive["attributes"]["_WEIGHT"]);
        assert!(
            weight.get("bufferView").is_none() && weight.get("sparse").is_none(),
            "{weight}"
        );
        // The morph target: zeros plus vertices 0 and 2, and both their copies.
        let target = accessor(&primitive["targets"][0]["POSITION"]);
        assert!(target.get("bufferView").is_none(), "{algorithm}: {target}");
        assert_eq!(target["sparse"]["count"], 4, "{algorithm}: {target}");
        assert_eq!(
            corner_elements(&output),
            corner_elements(&input),
            "{algorithm}"
        );
        assert_valid(&[output]);
    }
}

#[test]
fn integer_tangents_are_quantization_clean_and_read_back_within_their_error() {
    let dir = tempfile::tempdir().unwrap();
    fixtures::generate_torus(dir.path(), "torus.glb", 2000);
    let load = |name: &str| {
        let scene = tbn_formats::load(&dir.path().join(name), &Default::default()).unwrap();
        let primitive = scene.primitives.into_iter().next().unwrap();
        (
            primitive.tangents.expect("a TANGENT"),
            primitive.mesh.indices,
        )
    };
    let mut sizes = Vec::new();
    for format in ["float", "snorm16", "snorm8"] {
        let name = format!("{format}.glb");
        let out = tbn_in(
            dir.path(),
            &[
                "torus.glb",
                &name,
                "--backend",
                "cpu",
                "--tangent-format",
                format,
            ],
        );
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        sizes.push(std::fs::metadata(dir.path().join(&name)).unwrap().len());
        assert_valid(&[dir.path().join(&name)]);
    }
    // Same vertices and splits; the stored tangents within each format's stated error.
    let (float, indices) = load("float.glb");
    for (format, bound) in [("snorm16", 0.002), ("snorm8", 0.4)] {
        let (stored, stored_indices) = load(&format!("{format}.glb"));
        assert_eq!(stored_indices, indices, "{format}");
        for (a, b) in float.iter().zip(&stored) {
            assert!(tbn::angle_degrees(*a, *b) <= bound, "{format}: {a:?} {b:?}");
            assert_eq!(a[3], b[3], "{format}: w");
        }
        let doc = fixtures::glb_json(&dir.path().join(format!("{format}.glb")));
        for list in ["extensionsUsed", "extensionsRequired"] {
            assert!(
                doc[list]
                    .as_array()
                    .unwrap()
                    .iter()
                    .any(|e| e == "KHR_mesh_quantization"),
                "{format}: {list}"
            );
        }
    }
    // 16, 8 and 4 bytes of tangent per vertex.
    assert!(sizes[0] > sizes[1] && sizes[1] > sizes[2], "{sizes:?}");
}

/// What exporters write that tbn must carry through as it is: a texture whose image comes only
/// from an extension (no core `source`), a KTX2 file named as a core image (embedding it would
/// give it a type the core reference does not allow), and numbers that must come out as they
/// went in (17 significant digits).
#[test]
fn extension_images_ktx2_core_images_and_exact_numbers_pass_through() {
    let dir = tempfile::tempdir().unwrap();
    let mut doc = triangle_gltf();
    let webp = b"RIFF\x1a\x00\x00\x00WEBPVP8L\x0d\x00\x00\x00\x2f\x00\x00\x00\x10\x07\x10\x11\x11\x88\x88\xfe\x07\x00";
    std::fs::write(
        dir.path().join("t.ktx2"),
        b"\xABKTX 20\xBB\r\n\x1a\n rest of a KTX2 file",
    )
    .unwrap();
    doc["images"] = json!([
        { "uri": format!("data:image/webp;base64,{}", {
            use base64::Engine as _;
            base64::engine::general_purpose::STANDARD.encode(webp)
        }) },
        { "uri": "t.ktx2" }
    ]);
    doc["textures"] = json!([
        { "extensions": { "EXT_texture_webp": { "source": 0 } } },
        { "source": 1 }
    ]);
    doc["extensionsUsed"] = json!(["EXT_texture_webp"]);
    doc["materials"] = json!([{
        "normalTexture": { "index": 0 }, "occlusionTexture": { "index": 1 }
    }]);
    doc["meshes"][0]["primitives"][0]["material"] = 0.into();
    doc["nodes"][0]["translation"] = json!([0.029493184760212898, -1.2345678901234567e-7, 3.0]);
    std::fs::write(
        dir.path().join("in.gltf"),
        serde_json::to_string(&doc).unwrap(),
    )
    .unwrap();
    let out = tbn_in(dir.path(), &["in.gltf", "out.gltf", "--backend", "cpu"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let written = std::fs::read_to_string(dir.path().join("out.gltf")).unwrap();
    let json: Value = serde_json::from_str(&written).unwrap();
    assert_eq!(
        json["textures"][0]["extensions"]["EXT_texture_webp"]["source"],
        0
    );
    assert!(
        json["textures"][0].get("source").is_none(),
        "{}",
        json["textures"]
    );
    assert_eq!(json["images"][1]["uri"], "t.ktx2", "{}", json["images"]);
    assert!(
        stderr.contains("image/ktx2 is not a type its textures' references allow"),
        "{stderr}"
    );
    assert!(
        written.contains("0.029493184760212898"),
        "numbers rewritten: {}",
        json["nodes"]
    );
    assert_eq!(
        json["nodes"][0]["translation"][1].as_f64(),
        Some(-1.2345678901234567e-7)
    );
}

/// Primitives that index one shared vertex buffer, each using a subset (UniGLTF writes one per
/// mesh): each primitive's output holds the vertices it draws, not a copy of all of them, and
/// every attribute follows.
#[test]
fn primitives_sharing_one_vertex_buffer_write_only_the_vertices_they_draw() {
    use base64::Engine as _;
    let dir = tempfile::tempdir().unwrap();
    let n = 200usize; // triangles per primitive
    let mut positions = Vec::new();
    let mut uvs = Vec::new();
    let mut colours = Vec::new();
    let mut normals = Vec::new();
    for k in 0..2 * n {
        let (x, y) = ((k % 20) as f32, (k / 20) as f32);
        for p in [[x, y, 0.0], [x + 1.0, y, 0.0], [x, y + 1.0, 0.0]] {
            positions.push(p);
            uvs.push([p[0] / 20.0, p[1] / 20.0]);
            colours.push([k as f32 / 400.0, 0.5, 0.25, 1.0]);
            normals.push([0.0f32, 0.0, 1.0]);
        }
    }
    let v = positions.len();
    let first: Vec<u32> = (0..3 * n as u32).collect();
    let second: Vec<u32> = (3 * n as u32..6 * n as u32).collect();
    let mut blob = Vec::new();
    let mut views = Vec::new();
    for bytes in [
        bytemuck::cast_slice::<_, u8>(&positions),
        bytemuck::cast_slice(&uvs),
        bytemuck::cast_slice(&colours),
        bytemuck::cast_slice(&first),
        bytemuck::cast_slice(&second),
        bytemuck::cast_slice(&normals),
    ] {
        let at = append(&mut blob, bytes);
        views.push(json!({ "buffer": 0, "byteOffset": at, "byteLength": bytes.len() }));
    }
    let doc = json!({
        "asset": { "version": "2.0" },
        "scenes": [{ "nodes": [0] }], "nodes": [{ "mesh": 0 }],
        "meshes": [{ "primitives": [
            { "attributes": { "POSITION": 0, "NORMAL": 5, "TEXCOORD_0": 1, "COLOR_0": 2 }, "indices": 3 },
            { "attributes": { "POSITION": 0, "NORMAL": 5, "TEXCOORD_0": 1, "COLOR_0": 2 }, "indices": 4 }
        ] }],
        "buffers": [{ "byteLength": blob.len(), "uri": format!("data:application/octet-stream;base64,{}",
            base64::engine::general_purpose::STANDARD.encode(&blob)) }],
        "bufferViews": views,
        "accessors": [
            { "bufferView": 0, "componentType": 5126, "count": v, "type": "VEC3", "min": [0, 0, 0], "max": [20, 21, 0] },
            { "bufferView": 1, "componentType": 5126, "count": v, "type": "VEC2" },
            { "bufferView": 2, "componentType": 5126, "count": v, "type": "VEC4" },
            { "bufferView": 3, "componentType": 5125, "count": 3 * n, "type": "SCALAR" },
            { "bufferView": 4, "componentType": 5125, "count": 3 * n, "type": "SCALAR" },
            { "bufferView": 5, "componentType": 5126, "count": v, "type": "VEC3" }
        ]
    });
    std::fs::write(
        dir.path().join("shared.gltf"),
        serde_json::to_vec(&doc).unwrap(),
    )
    .unwrap();
    let out = tbn_in(
        dir.path(),
        &["shared.gltf", "out.glb", "--backend", "cpu", "-q"],
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let input_bytes = blob.len();
    let output = tbn_formats::load(&dir.path().join("out.glb"), &Default::default()).unwrap();
    for (k, primitive) in output.primitives.iter().enumerate() {
        assert_eq!(
            primitive.mesh.vertex_count(),
            3 * n,
            "primitive {k}: its own vertices only"
        );
        let colour = primitive
            .attributes
            .iter()
            .find(|a| a.semantic == "COLOR_0")
            .unwrap();
        assert_eq!(colour.count(), 3 * n);
        let expected: &[f32] = bytemuck::cast_slice(&colours[k * 3 * n..(k + 1) * 3 * n]);
        assert_eq!(
            bytemuck::cast_slice::<u8, f32>(&colour.data),
            expected,
            "primitive {k}"
        );
    }
    let written = std::fs::metadata(dir.path().join("out.glb")).unwrap().len() as usize;
    // The input's data, plus a tangent and a normal per vertex, plus the GLB framing and JSON.
    assert!(
        written < input_bytes + v * 28 + 4096,
        "{written} bytes from {input_bytes}"
    );
}

/// A glTF with `mesh`'s vertices in one interleaved bufferView (position, normal, uv; 32-byte
/// stride) when `interleaved`, in one view per attribute otherwise, and its indices after them.
fn sphere_gltf(mesh: &tbn::Mesh, interleaved: bool) -> Value {
    let normals = mesh.normals.as_ref().unwrap();
    let n = mesh.positions.len();
    let mut bytes: Vec<u8> = Vec::new();
    let attributes: [&[f32]; 3] = [
        bytemuck::cast_slice(&mesh.positions),
        bytemuck::cast_slice(normals),
        bytemuck::cast_slice(&mesh.uvs),
    ];
    let widths = [3, 3, 2];
    let mut views = Vec::new();
    let mut offsets = [0usize; 3];
    if interleaved {
        for v in 0..n {
            for (values, width) in attributes.iter().zip(widths) {
                bytes.extend_from_slice(bytemuck::cast_slice(&values[v * width..][..width]));
            }
        }
        views.push(json!({ "buffer": 0, "byteLength": bytes.len(), "byteStride": 32 }));
        offsets = [0, 12, 24];
    } else {
        for values in attributes {
            views.push(
                json!({ "buffer": 0, "byteOffset": bytes.len(), "byteLength": values.len() * 4 }),
            );
            bytes.extend_from_slice(bytemuck::cast_slice(values));
        }
    }
    let index_view = views.len();
    views.push(
        json!({ "buffer": 0, "byteOffset": bytes.len(), "byteLength": mesh.indices.len() * 4 }),
    );
    bytes.extend_from_slice(bytemuck::cast_slice(&mesh.indices));
    let view_of = |k: usize| if interleaved { 0 } else { k };
    let (lowest, highest) =
        mesh.positions
            .iter()
            .fold(([f32::MAX; 3], [f32::MIN; 3]), |(lo, hi), p| {
                (
                    std::array::from_fn(|i| lo[i].min(p[i])),
                    std::array::from_fn(|i| hi[i].max(p[i])),
                )
            });
    use base64::Engine as _;
    json!({
        "asset": { "version": "2.0" },
        "scene": 0, "scenes": [{ "nodes": [0] }], "nodes": [{ "mesh": 0 }],
        "meshes": [{ "primitives": [{
            "attributes": { "POSITION": 0, "NORMAL": 1, "TEXCOORD_0": 2 }, "indices": 3 }] }],
        "accessors": [
            { "bufferView": view_of(0), "byteOffset": offsets[0], "componentType": 5126,
              "count": n, "type": "VEC3", "min": lowest, "max": highest },
            { "bufferView": view_of(1), "byteOffset": offsets[1], "componentType": 5126,
              "count": n, "type": "VEC3" },
            { "bufferView": view_of(2), "byteOffset": offsets[2], "componentType": 5126,
              "count": n, "type": "VEC2" },
            { "bufferView": index_view, "componentType": 5125, "count": mesh.indices.len(),
              "type": "SCALAR" },
        ],
        "bufferViews": views,
        "buffers": [{ "byteLength": bytes.len(), "uri": format!(
            "data:application/octet-stream;base64,{}",
            base64::engine::general_purpose::STANDARD.encode(&bytes)) }],
    })
}

#[test]
fn interleaved_vertices_read_as_the_same_mesh_as_separate_views() {
    let dir = tempfile::tempdir().unwrap();
    let mesh = tbn::generate::uv_sphere(12, 8);
    let mut loaded = Vec::new();
    for interleaved in [false, true] {
        let path = dir.path().join(format!("sphere-{interleaved}.gltf"));
        std::fs::write(
            &path,
            serde_json::to_vec(&sphere_gltf(&mesh, interleaved)).unwrap(),
        )
        .unwrap();
        let scene = tbn_formats::load(&path, &Default::default()).unwrap();
        assert_eq!(scene.primitives.len(), 1);
        loaded.push(scene.primitives[0].mesh.clone());
    }
    let [separate, interleaved] = [&loaded[0], &loaded[1]];
    assert_eq!(separate.positions, mesh.positions);
    assert_eq!(separate.normals, mesh.normals);
    assert_eq!(separate.indices, mesh.indices);
    assert_eq!(interleaved.positions, separate.positions);
    assert_eq!(interleaved.normals, separate.normals);
    assert_eq!(interleaved.uvs, separate.uvs);
    assert_eq!(interleaved.indices, separate.indices);
}
