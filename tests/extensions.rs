//! glTF as newer pipelines write it: extensions that relax a core object load (tbn checks only
//! what it reads and carries the rest through), and the output keeps them, validator-clean.

mod fixtures;

use fixtures::{assert_valid, tbn_in, triangle_gltf};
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
