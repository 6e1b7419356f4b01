//! Whole-file conversions: every mesh in tests/data and the generated fixtures convert to
//! .glb and .gltf, keep everything else in the file, and pass the Khronos glTF validator
//! (npm gltf-validator, through tests/validate.mjs) with 0 errors.

mod common;
mod fixtures;

use fixtures::validate;

use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use tbn::Algorithm;
use tbn_formats::{self as io, Limits};

fn convert(input: &Path, output: &Path, algorithm: Algorithm) {
    let scene = io::load(input, &Limits::default()).unwrap_or_else(|e| panic!("{e}"));
    let results: Vec<_> = scene
        .primitives
        .iter()
        .map(|p| {
            algorithm
                .compute_cpu(&p.mesh, &p.label)
                .unwrap_or_else(|e| panic!("{e}"))
        })
        .collect();
    io::write_gltf(&scene, &results, output, Default::default()).unwrap();
}

#[test]
fn every_corpus_file_converts_and_passes_the_validator() {
    let dir = tempfile::tempdir().unwrap();
    let mut outputs = Vec::new();
    let mut inputs = Vec::new();
    for (i, input) in common::corpus_mesh_files().iter().enumerate() {
        for (algorithm, extension) in [
            (Algorithm::Mikktspace, "glb"),
            (Algorithm::Mikktspace, "gltf"),
            (Algorithm::Lengyel, "glb"),
        ] {
            let output = dir.path().join(format!(
                "{i:02}-{}-{}.{extension}",
                input.file_stem().unwrap().to_string_lossy(),
                algorithm.name()
            ));
            convert(input, &output, algorithm);
            outputs.push(output);
            inputs.push(input.clone());
        }
    }
    for (name, mesh) in [
        ("torus", tbn::generate::mirrored_torus(48, 24)),
        ("sphere", tbn::generate::uv_sphere(32, 16)),
        ("grid", tbn::generate::grid(20, 4.0, true)),
    ] {
        let scene = io::scene_from_mesh(name, mesh);
        for algorithm in [Algorithm::Mikktspace, Algorithm::Lengyel] {
            let results = vec![algorithm
                .compute_cpu(&scene.primitives[0].mesh, name)
                .unwrap()];
            let output = dir
                .path()
                .join(format!("generated-{name}-{}.glb", algorithm.name()));
            io::write_gltf(&scene, &results, &output, Default::default()).unwrap();
            outputs.push(output);
            inputs.push(PathBuf::new());
        }
    }
    assert!(outputs.len() >= 60, "{} outputs", outputs.len());
    let Some(reports) = validate(&outputs) else {
        return;
    };
    // Errors the input file already has (images it names that are not there) are not ours.
    let gltf_inputs: Vec<PathBuf> = inputs
        .iter()
        .filter(|p| p.extension().is_some_and(|e| e == "gltf"))
        .cloned()
        .collect();
    let input_errors: Vec<String> = validate(&gltf_inputs)
        .unwrap_or_default()
        .into_iter()
        .flat_map(|(_, _, m)| m)
        .collect();
    let mut failures = Vec::new();
    for (file, errors, messages) in reports {
        let ours: Vec<&String> = messages
            .iter()
            .filter(|m| {
                !(m.starts_with("IO_ERROR /images/")
                    && input_errors
                        .iter()
                        .any(|i| i.split(' ').nth(1) == m.split(' ').nth(1)))
            })
            .collect();
        if errors as usize > messages.len() - ours.len() {
            failures.push(format!("{file}: {errors} errors: {ours:?}"));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// A glTF using most of what the format carries: a normal texture on TEXCOORD_1, vertex colours,
/// a morph target, extras and an unknown extension, an external image.
fn rich_gltf(dir: &Path) -> PathBuf {
    std::fs::copy(
        common::corpus().join("obj/spot/spot_texture.png"),
        dir.join("normal.png"),
    )
    .unwrap();
    // A 3 x 2 vertex strip of two quads; TEXCOORD_1 mirrors u on the right quad.
    let positions: Vec<f32> = vec![
        0., 0., 0., 1., 0., 0., 2., 0., 0., 0., 1., 0., 1., 1., 0., 2., 1., 0.,
    ];
    let normals: Vec<f32> = [0f32, 0., 1.].repeat(6);
    let uv0: Vec<f32> = vec![0., 1., 0.5, 1., 1., 1., 0., 0., 0.5, 0., 1., 0.];
    let uv1: Vec<f32> = vec![0., 1., 1., 1., 0., 1., 0., 0., 1., 0., 0., 0.];
    let colors: Vec<u8> = (0..6u8)
        .flat_map(|i| [i * 40, 255 - i * 40, 7, 255])
        .collect();
    let deltas: Vec<f32> = (0..6).flat_map(|i| [0., 0., i as f32 * 0.1]).collect();
    let indices: Vec<u16> = vec![0, 1, 4, 0, 4, 3, 1, 2, 5, 1, 5, 4];
    let mut bin = Vec::new();
    let mut views = Vec::new();
    for bytes in [
        bytemuck::cast_slice::<f32, u8>(&positions).to_vec(),
        bytemuck::cast_slice(&normals).to_vec(),
        bytemuck::cast_slice(&uv0).to_vec(),
        bytemuck::cast_slice(&uv1).to_vec(),
        colors,
        bytemuck::cast_slice(&deltas).to_vec(),
        bytemuck::cast_slice(&indices).to_vec(),
    ] {
        views.push(json!({ "buffer": 0, "byteOffset": bin.len(), "byteLength": bytes.len() }));
        bin.extend_from_slice(&bytes);
        while bin.len() % 4 != 0 {
            bin.push(0);
        }
    }
    std::fs::write(dir.join("rich.bin"), &bin).unwrap();
    let document = json!({
        "asset": { "version": "2.0", "generator": "tbn test" },
        "extensionsUsed": ["EXT_tbn_test_only"],
        "scene": 0,
        "scenes": [{ "nodes": [0], "extras": { "scene": "kept" } }],
        "nodes": [{ "name": "root", "children": [1], "translation": [1, 2, 3] }, { "mesh": 0, "name": "child", "extensions": { "EXT_tbn_test_only": { "kept": true } } }],
        "meshes": [{ "name": "strip", "weights": [0.5], "extras": { "mesh": 1 }, "primitives": [{
            "attributes": { "POSITION": 0, "NORMAL": 1, "TEXCOORD_0": 2, "TEXCOORD_1": 3, "COLOR_0": 4 },
            "targets": [{ "POSITION": 5 }], "indices": 6, "material": 0 }] }],
        "materials": [{ "name": "mat", "normalTexture": { "index": 0, "texCoord": 1 }, "extras": { "material": "kept" } }],
        "textures": [{ "source": 0, "sampler": 0 }],
        "samplers": [{ "magFilter": 9729 }],
        "images": [{ "uri": "normal.png" }],
        "buffers": [{ "byteLength": bin.len(), "uri": "rich.bin" }],
        "bufferViews": views,
        "accessors": [
            { "bufferView": 0, "componentType": 5126, "count": 6, "type": "VEC3", "min": [0, 0, 0], "max": [2, 1, 0] },
            { "bufferView": 1, "componentType": 5126, "count": 6, "type": "VEC3" },
            { "bufferView": 2, "componentType": 5126, "count": 6, "type": "VEC2" },
            { "bufferView": 3, "componentType": 5126, "count": 6, "type": "VEC2" },
            { "bufferView": 4, "componentType": 5121, "normalized": true, "count": 6, "type": "VEC4" },
            { "bufferView": 5, "componentType": 5126, "count": 6, "type": "VEC3", "min": [0, 0, 0], "max": [0, 0, 0.5] },
            { "bufferView": 6, "componentType": 5123, "count": 12, "type": "SCALAR" }
        ]
    });
    let path = dir.join("rich.gltf");
    std::fs::write(&path, serde_json::to_vec_pretty(&document).unwrap()).unwrap();
    path
}

#[test]
fn nothing_is_lost_and_split_vertices_carry_every_attribute() {
    let dir = tempfile::tempdir().unwrap();
    let input = rich_gltf(dir.path());
    let scene = io::load(&input, &Limits::default()).unwrap();
    let primitive = &scene.primitives[0];
    // The normal texture names TEXCOORD_1, whose right quad is mirrored.
    let result = tbn::Algorithm::Mikktspace
        .compute_cpu(&primitive.mesh, &primitive.label)
        .unwrap();
    assert_eq!(
        result.stats.split_vertices, 2,
        "the two vertices on the mirror seam"
    );
    let out_dir = tempfile::tempdir().unwrap();
    let output = out_dir.path().join("rich-out.glb");
    io::write_gltf(
        &scene,
        std::slice::from_ref(&result),
        &output,
        Default::default(),
    )
    .unwrap();

    let written = io::load(&output, &Limits::default()).unwrap();
    let json = &written.json;
    assert_eq!(json["scenes"][0]["extras"]["scene"], "kept");
    assert_eq!(json["nodes"][0]["translation"], json!([1, 2, 3]));
    assert_eq!(
        json["nodes"][1]["extensions"]["EXT_tbn_test_only"]["kept"],
        true
    );
    assert_eq!(json["meshes"][0]["extras"]["mesh"], 1);
    assert_eq!(json["meshes"][0]["weights"], json!([0.5]));
    assert_eq!(json["materials"][0]["extras"]["material"], "kept");
    assert_eq!(json["materials"][0]["normalTexture"]["texCoord"], 1);
    assert_eq!(json["samplers"][0]["magFilter"], 9729);
    assert_eq!(
        json["images"][0]["mimeType"], "image/png",
        "the external image is embedded"
    );
    assert_eq!(json["extensionsUsed"], json!(["EXT_tbn_test_only"]));

    let out = &written.primitives[0];
    let vertex_count = result.tangents.len();
    assert_eq!(out.mesh.vertex_count(), vertex_count);
    for semantic in ["POSITION", "NORMAL", "TEXCOORD_0", "TEXCOORD_1", "COLOR_0"] {
        let before = primitive
            .attributes
            .iter()
            .find(|a| a.semantic == semantic)
            .unwrap();
        let after = out
            .attributes
            .iter()
            .find(|a| a.semantic == semantic)
            .unwrap();
        assert_eq!(
            (after.component_type, &after.kind, after.normalized),
            (before.component_type, &before.kind, before.normalized)
        );
        assert_eq!(
            after.data,
            before.gather(&result.source, before.element_size),
            "{semantic} remapped"
        );
    }
    assert_eq!(out.targets.len(), 1);
    assert_eq!(
        out.targets[0][0].data,
        primitive.targets[0][0].gather(&result.source, 12),
        "morph target remapped"
    );
    assert_eq!(out.mesh.indices, result.indices);
    // The stored TANGENT is the computed one.
    let tangent =
        written.json["accessors"][written.json["meshes"][0]["primitives"][0]["attributes"]
            ["TANGENT"]
            .as_u64()
            .unwrap() as usize]
            .clone();
    assert_eq!(tangent["count"], vertex_count);

    // A .gltf output beside its .bin validates too.
    let gltf_output = out_dir.path().join("rich-out.gltf");
    io::write_gltf(
        &scene,
        std::slice::from_ref(&result),
        &gltf_output,
        Default::default(),
    )
    .unwrap();
    if let Some(reports) = validate(&[output, gltf_output]) {
        for (file, errors, messages) in reports {
            assert_eq!(errors, 0, "{file}: {messages:?}");
        }
    }
}

/// The bytes of accessor `index` of a loaded document (tightly packed views only).
fn accessor_bytes(scene: &tbn_formats::Scene, index: usize) -> Vec<u8> {
    let accessor = &scene.json["accessors"][index];
    let view = &scene.json["bufferViews"][accessor["bufferView"].as_u64().unwrap() as usize];
    let start = view["byteOffset"].as_u64().unwrap_or(0) as usize
        + accessor["byteOffset"].as_u64().unwrap_or(0) as usize;
    let length = view["byteLength"].as_u64().unwrap() as usize;
    scene.buffers[view["buffer"].as_u64().unwrap() as usize][start..start + length].to_vec()
}

#[test]
fn replaced_attributes_are_dropped_and_every_other_reference_is_renumbered() {
    let dir = tempfile::tempdir().unwrap();
    let input = rich_gltf(dir.path());
    let mut document: Value = serde_json::from_slice(&std::fs::read(&input).unwrap()).unwrap();
    // No unknown extension: the writer may drop data. An animation and a skin with data of
    // their own after the mesh's, and a points primitive sharing the mesh's POSITION.
    document.as_object_mut().unwrap().remove("extensionsUsed");
    document["nodes"][1]
        .as_object_mut()
        .unwrap()
        .remove("extensions");
    let bin_path = dir.path().join("rich.bin");
    let mut bin = std::fs::read(&bin_path).unwrap();
    let times = [0f32, 1.0];
    let moves = [0f32, 0., 0., 1., 2., 3.];
    let matrices: Vec<f32> = (0..16)
        .map(|i| if i % 5 == 0 { 1.0 } else { 0.0 })
        .collect();
    for (bytes, accessor) in [
        (
            bytemuck::cast_slice::<f32, u8>(&times).to_vec(),
            json!({ "componentType": 5126, "count": 2, "type": "SCALAR", "min": [0], "max": [1] }),
        ),
        (
            bytemuck::cast_slice(&moves).to_vec(),
            json!({ "componentType": 5126, "count": 2, "type": "VEC3" }),
        ),
        (
            bytemuck::cast_slice(&matrices).to_vec(),
            json!({ "componentType": 5126, "count": 1, "type": "MAT4" }),
        ),
    ] {
        let views = document["bufferViews"].as_array_mut().unwrap();
        views.push(json!({ "buffer": 0, "byteOffset": bin.len(), "byteLength": bytes.len() }));
        let mut accessor = accessor;
        accessor["bufferView"] = (views.len() - 1).into();
        document["accessors"].as_array_mut().unwrap().push(accessor);
        bin.extend_from_slice(&bytes);
    }
    std::fs::write(&bin_path, &bin).unwrap();
    document["buffers"][0]["byteLength"] = bin.len().into();
    document["animations"] = json!([{ "samplers": [{ "input": 7, "output": 8 }],
        "channels": [{ "sampler": 0, "target": { "node": 1, "path": "translation" } }] }]);
    document["skins"] = json!([{ "joints": [0], "inverseBindMatrices": 9 }]);
    document["meshes"]
        .as_array_mut()
        .unwrap()
        .push(json!({ "primitives": [{ "attributes": { "POSITION": 0 }, "mode": 0 }] }));
    document["nodes"]
        .as_array_mut()
        .unwrap()
        .push(json!({ "mesh": 1 }));
    document["scenes"][0]["nodes"] = json!([0, 2]);
    std::fs::write(&input, serde_json::to_vec(&document).unwrap()).unwrap();

    let scene = io::load(&input, &Limits::default()).unwrap();
    let primitive = &scene.primitives[0];
    let result = tbn::Algorithm::Mikktspace
        .compute_cpu(&primitive.mesh, &primitive.label)
        .unwrap();
    let output = dir.path().join("pruned.glb");
    io::write_gltf(
        &scene,
        std::slice::from_ref(&result),
        &output,
        Default::default(),
    )
    .unwrap();
    let written = io::load(&output, &Limits::default()).unwrap();
    let json = &written.json;
    // Kept: POSITION (the points use it) and the three animation and skin accessors, in their
    // old order; then the new primitive's five attributes, TANGENT, indices and target.
    assert_eq!(json["accessors"].as_array().unwrap().len(), 4 + 8);
    assert_eq!(
        json["meshes"][1]["primitives"][0]["attributes"]["POSITION"],
        0
    );
    assert_eq!(
        json["animations"][0]["samplers"][0],
        json!({ "input": 1, "output": 2 })
    );
    assert_eq!(json["skins"][0]["inverseBindMatrices"], 3);
    assert_eq!(accessor_bytes(&written, 0), accessor_bytes(&scene, 0));
    assert_eq!(accessor_bytes(&written, 1), accessor_bytes(&scene, 7));
    assert_eq!(accessor_bytes(&written, 2), accessor_bytes(&scene, 8));
    assert_eq!(accessor_bytes(&written, 3), accessor_bytes(&scene, 9));
    // Views: the four kept, the embedded image, then the new data.
    let old_views = json["bufferViews"].as_array().unwrap().len();
    assert_eq!(old_views, 4 + 1 + 8);
    // The new buffer holds the kept views, the image and the new attributes, not the old ones.
    let image = std::fs::metadata(dir.path().join("normal.png"))
        .unwrap()
        .len() as usize;
    let vertices = result.tangents.len();
    let new_data = vertices * (12 + 12 + 8 + 8 + 4 + 12 + 16) + 4 * result.indices.len();
    let kept = 72 + 8 + 24 + 64;
    assert!(
        written.buffers[0].len() <= kept + image + new_data + 16 * 14,
        "{} bytes",
        written.buffers[0].len()
    );
    if let Some(reports) = validate(&[output]) {
        for (file, errors, messages) in reports {
            assert_eq!(errors, 0, "{file}: {messages:?}");
        }
    }
}

#[test]
fn strips_and_fans_become_triangles_and_points_pass_through() {
    let dir = tempfile::tempdir().unwrap();
    let input = rich_gltf(dir.path());
    let mut document: Value = serde_json::from_slice(&std::fs::read(&input).unwrap()).unwrap();
    let strip = json!({ "attributes": { "POSITION": 0, "NORMAL": 1, "TEXCOORD_0": 2 }, "mode": 5 });
    let fan = json!({ "attributes": { "POSITION": 0, "NORMAL": 1, "TEXCOORD_0": 2 }, "mode": 6 });
    let points = json!({ "attributes": { "POSITION": 0 }, "mode": 0 });
    document["meshes"][0]["primitives"] = json!([strip, fan, points]);
    std::fs::write(&input, serde_json::to_vec(&document).unwrap()).unwrap();
    let scene = io::load(&input, &Limits::default()).unwrap();
    assert_eq!(scene.primitives.len(), 2, "points are not processed");
    assert_eq!(
        scene.primitives[0].mesh.triangle_count(),
        4,
        "6-vertex strip"
    );
    assert_eq!(&scene.primitives[0].mesh.indices[..6], &[0, 1, 2, 2, 1, 3]);
    assert_eq!(&scene.primitives[1].mesh.indices[..6], &[1, 2, 0, 2, 3, 0]);
    let results: Vec<_> = scene
        .primitives
        .iter()
        .map(|p| {
            tbn::Algorithm::Mikktspace
                .compute_cpu(&p.mesh, &p.label)
                .unwrap()
        })
        .collect();
    let output = dir.path().join("modes.glb");
    io::write_gltf(&scene, &results, &output, Default::default()).unwrap();
    let written = io::load(&output, &Limits::default()).unwrap();
    assert_eq!(written.json["meshes"][0]["primitives"][0]["mode"], 4);
    assert_eq!(written.json["meshes"][0]["primitives"][2]["mode"], 0);
    assert_eq!(
        written.json["meshes"][0]["primitives"][2]["attributes"],
        json!({ "POSITION": 0 })
    );
}

#[test]
fn missing_gltf_normals_become_flat_normals() {
    let dir = tempfile::tempdir().unwrap();
    let input = rich_gltf(dir.path());
    let mut document: Value = serde_json::from_slice(&std::fs::read(&input).unwrap()).unwrap();
    document["meshes"][0]["primitives"][0]["attributes"]
        .as_object_mut()
        .unwrap()
        .remove("NORMAL");
    std::fs::write(&input, serde_json::to_vec(&document).unwrap()).unwrap();
    let scene = io::load(&input, &Limits::default()).unwrap();
    let primitive = &scene.primitives[0];
    assert!(primitive.normals_generated);
    assert_eq!(
        primitive.mesh.vertex_count(),
        12,
        "unwelded: one vertex per corner"
    );
    assert!(primitive
        .mesh
        .normals
        .as_ref()
        .unwrap()
        .iter()
        .all(|n| *n == [0.0, 0.0, 1.0]));
    assert_eq!(primitive.targets[0][0].count(), 12);
}

#[test]
fn obj_objects_become_meshes_with_material_names() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("m.mtl"),
        "newmtl red\nKd 1 0 0\nnewmtl blue\nKd 0 0 1\n",
    )
    .unwrap();
    std::fs::write(
        dir.path().join("two.obj"),
        "mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n\
         o first\nusemtl red\nf 1/1 2/2 3/3 4/4\no second\nusemtl blue\nf 1/1 3/3 4/4\n",
    )
    .unwrap();
    let scene = io::load(&dir.path().join("two.obj"), &Limits::default()).unwrap();
    assert_eq!(scene.primitives.len(), 2);
    let results: Vec<_> = scene
        .primitives
        .iter()
        .map(|p| {
            tbn::Algorithm::Mikktspace
                .compute_cpu(&p.mesh, &p.label)
                .unwrap()
        })
        .collect();
    let output = dir.path().join("two.glb");
    io::write_gltf(&scene, &results, &output, Default::default()).unwrap();
    let written = io::load(&output, &Limits::default()).unwrap();
    let names: Vec<&str> = written.json["meshes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["first", "second"]);
    let materials: Vec<&str> = written.json["materials"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["name"].as_str().unwrap())
        .collect();
    assert_eq!(materials, ["red", "blue"]);
    assert_eq!(written.json["meshes"][1]["primitives"][0]["material"], 1);
    // OBJ v points up; glTF stores (u, 1 - v).
    let uv = written.primitives[0]
        .attributes
        .iter()
        .find(|a| a.semantic == "TEXCOORD_0")
        .unwrap();
    let first: &[f32] = &bytemuck::pod_collect_to_vec::<u8, f32>(&uv.data)[..2];
    assert_eq!(first, [0.0, 1.0]);
}

#[test]
fn quads_split_along_the_shorter_uv_diagonal() {
    let dir = tempfile::tempdir().unwrap();
    // Diagonal 1-3 is shorter in UV space (0.2 versus 1.4).
    std::fs::write(
        dir.path().join("q.obj"),
        "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 0.9 0.5\nvt 1 1\nvt 0.8 0.5\nf 1/1 2/2 3/3 4/4\n",
    )
    .unwrap();
    let scene = io::load(&dir.path().join("q.obj"), &Limits::default()).unwrap();
    let mesh = &scene.primitives[0].mesh;
    let corner_uv: Vec<[f32; 2]> = mesh.indices.iter().map(|&i| mesh.uvs[i as usize]).collect();
    assert_eq!(
        corner_uv[..3],
        [[0.0, 0.0], [0.9, 0.5], [0.8, 0.5]],
        "triangle 0-1-3"
    );
    assert_eq!(
        corner_uv[3..],
        [[0.9, 0.5], [1.0, 1.0], [0.8, 0.5]],
        "triangle 1-2-3"
    );
}
