//! Which primitives get tangents, as the README's tangent policy says: an authored TANGENT is
//! kept unless --overwrite, primitives without texture coordinates get none (and no invented
//! attribute), --only-normal-mapped skips the others, the UV set follows the normal texture
//! (then the clearcoat normal texture), and a zero normal is written as the normal tbn used.
//! Each case reads the output back with the gltf crate.

mod fixtures;

use fixtures::{tbn_in, triangle_gltf};
use serde_json::{json, Value};
use std::path::Path;

/// Appends `bytes` as a new data-URI buffer with one view and one accessor; returns the
/// accessor's index.
fn add_accessor(
    doc: &mut Value,
    bytes: &[u8],
    component_type: u32,
    count: usize,
    kind: &str,
) -> usize {
    use base64::Engine as _;
    let uri = format!(
        "data:application/octet-stream;base64,{}",
        base64::engine::general_purpose::STANDARD.encode(bytes)
    );
    let buffers = doc["buffers"].as_array_mut().unwrap();
    buffers.push(json!({ "byteLength": bytes.len(), "uri": uri }));
    let buffer = buffers.len() - 1;
    let views = doc["bufferViews"].as_array_mut().unwrap();
    views.push(json!({ "buffer": buffer, "byteLength": bytes.len() }));
    let view = views.len() - 1;
    let accessors = doc["accessors"].as_array_mut().unwrap();
    accessors.push(json!({ "bufferView": view, "componentType": component_type, "count": count, "type": kind }));
    accessors.len() - 1
}

/// A triangle primitive of the fixture's accessors with `extra` attributes (and the given
/// attributes removed).
fn primitive(extra: &[(&str, usize)], without: &[&str], material: Option<usize>) -> Value {
    let mut attributes = json!({ "POSITION": 0, "NORMAL": 1, "TEXCOORD_0": 2 });
    for name in without {
        attributes.as_object_mut().unwrap().remove(*name);
    }
    for (name, accessor) in extra {
        attributes[*name] = (*accessor).into();
    }
    let mut primitive = json!({ "attributes": attributes, "indices": 3 });
    if let Some(m) = material {
        primitive["material"] = m.into();
    }
    primitive
}

const AUTHORED: [[f32; 4]; 3] = [
    [0.0, 1.0, 0.0, -1.0],
    [0.0, 1.0, 0.0, -1.0],
    [0.0, 1.0, 0.0, -1.0],
];

/// One output primitive: its attribute names, TANGENT and NORMAL.
type Written = (Vec<String>, Option<Vec<[f32; 4]>>, Vec<[f32; 3]>);

/// Writes `doc` as in.gltf, runs tbn with `args`, and returns the output's primitives plus
/// stderr.
fn run(dir: &Path, doc: &Value, args: &[&str]) -> (Vec<Written>, String) {
    std::fs::write(dir.join("in.gltf"), serde_json::to_vec(doc).unwrap()).unwrap();
    let mut all = vec!["in.gltf", "out.glb", "--backend", "cpu"];
    all.extend(args);
    let out = tbn_in(dir, &all);
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "{stderr}");
    let bytes = std::fs::read(dir.join("out.glb")).unwrap();
    // Not gltf::import: it would decode the (absent) images. The gltf crate knows no
    // KHR_mesh_quantization; the Khronos validator checks those files instead.
    let gltf::Gltf { document, blob } = if doc["extensionsRequired"].is_array() {
        gltf::Gltf::from_slice_without_validation(&bytes)
    } else {
        gltf::Gltf::from_slice(&bytes)
    }
    .expect("a valid output");
    let buffers = gltf::import_buffers(&document, None, blob).unwrap();
    let primitives = document
        .meshes()
        .flat_map(|m| m.primitives().collect::<Vec<_>>())
        .map(|p| {
            let reader = p.reader(|b| Some(&buffers[b.index()]));
            let mut names: Vec<String> = p.attributes().map(|(s, _)| s.to_string()).collect();
            names.sort();
            (
                names,
                reader.read_tangents().map(|t| t.collect()),
                reader
                    .read_normals()
                    .map(|n| n.collect())
                    .unwrap_or_default(),
            )
        })
        .collect();
    (primitives, stderr)
}

#[test]
fn an_authored_tangent_is_kept_unless_overwrite_and_the_others_are_computed() {
    let dir = tempfile::tempdir().unwrap();
    let mut doc = triangle_gltf();
    let tangent = add_accessor(&mut doc, bytemuck::cast_slice(&AUTHORED), 5126, 3, "VEC4");
    doc["meshes"][0]["primitives"] = json!([
        primitive(&[("TANGENT", tangent)], &[], None),
        primitive(&[], &[], None)
    ]);
    let (kept, stderr) = run(dir.path(), &doc, &["-q"]);
    assert_eq!(
        kept[0].1.as_deref(),
        Some(&AUTHORED[..]),
        "the authored TANGENT is kept"
    );
    assert!(
        stderr.contains("primitive 0: kept its TANGENT (--overwrite replaces it)"),
        "{stderr}"
    );
    assert!(
        kept[1]
            .1
            .as_ref()
            .is_some_and(|t| t[0] == [1.0, 0.0, 0.0, 1.0]),
        "{:?}",
        kept[1].1
    );
    let (overwritten, stderr) = run(dir.path(), &doc, &["--overwrite"]);
    assert!(!stderr.contains("kept"), "{stderr}");
    assert_eq!(overwritten[0].1, overwritten[1].1, "both computed");
    assert_ne!(overwritten[0].1.as_deref(), Some(&AUTHORED[..]));
}

#[test]
fn a_primitive_without_texture_coordinates_gets_no_tangent_and_keeps_its_attributes() {
    let dir = tempfile::tempdir().unwrap();
    let mut doc = triangle_gltf();
    doc["meshes"][0]["primitives"] = json!([
        primitive(&[], &["TEXCOORD_0"], None),
        primitive(&[], &[], None)
    ]);
    let (primitives, stderr) = run(dir.path(), &doc, &["--quiet"]);
    assert_eq!(
        primitives[0].0,
        ["NORMAL", "POSITION"],
        "nothing added, nothing lost"
    );
    assert_eq!(primitives[0].1, None);
    assert!(
        stderr.contains("primitive 0: no texture coordinates: left without TANGENT"),
        "{stderr}"
    );
    assert!(primitives[1].1.is_some());
}

#[test]
fn an_obj_without_uvs_gets_neither_an_invented_texcoord_nor_a_tangent() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("in.obj"),
        "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvn 0 0 1\nf 1//1 2//1 3//1 4//1\n",
    )
    .unwrap();
    let out = tbn_in(dir.path(), &["in.obj", "out.glb", "--backend", "cpu", "-q"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(
        stderr.contains("no texture coordinates: left without TANGENT"),
        "{stderr}"
    );
    let (document, _, _) = gltf::import(dir.path().join("out.glb")).unwrap();
    let primitive = document
        .meshes()
        .next()
        .unwrap()
        .primitives()
        .next()
        .unwrap();
    let mut names: Vec<String> = primitive.attributes().map(|(s, _)| s.to_string()).collect();
    names.sort();
    assert_eq!(names, ["NORMAL", "POSITION"]);
}

#[test]
fn only_normal_mapped_follows_the_material_and_the_uv_set_its_normal_texture_names() {
    let dir = tempfile::tempdir().unwrap();
    let mut doc = triangle_gltf();
    // TEXCOORD_1: the same triangle's uvs turned a quarter, so its tangents differ.
    let turned: [[f32; 2]; 3] = [[0.0, 0.0], [0.0, 1.0], [1.0, 0.0]];
    let second = add_accessor(&mut doc, bytemuck::cast_slice(&turned), 5126, 3, "VEC2");
    doc["images"] = json!([{ "uri": "missing.png" }]);
    doc["textures"] = json!([{ "source": 0 }]);
    doc["materials"] = json!([
        { "normalTexture": { "index": 0, "texCoord": 1 } },
        { "extensions": { "KHR_materials_clearcoat": { "clearcoatNormalTexture": { "index": 0, "texCoord": 1 } } } },
        { "pbrMetallicRoughness": {} }
    ]);
    doc["extensionsUsed"] = json!(["KHR_materials_clearcoat"]);
    doc["meshes"][0]["primitives"] = json!([
        primitive(&[("TEXCOORD_1", second)], &[], Some(0)),
        primitive(&[("TEXCOORD_1", second)], &[], Some(1)),
        primitive(&[("TEXCOORD_1", second)], &[], Some(2)),
    ]);
    let (primitives, stderr) = run(dir.path(), &doc, &["--only-normal-mapped"]);
    let along_first = primitives[0].1.as_ref().expect("normal-mapped: computed")[0];
    assert_eq!(
        primitives[1]
            .1
            .as_ref()
            .expect("clearcoat normal: computed")[0],
        along_first
    );
    assert_ne!(
        along_first,
        [1.0, 0.0, 0.0, 1.0],
        "follows TEXCOORD_1, not TEXCOORD_0"
    );
    assert_eq!(primitives[2].1, None);
    assert!(
        stderr.contains("primitive 2: no normal texture: left without TANGENT"),
        "{stderr}"
    );
    let (all, _) = run(dir.path(), &doc, &[]);
    assert_eq!(
        all[2].1.as_ref().unwrap()[0],
        [1.0, 0.0, 0.0, 1.0],
        "material 2 uses TEXCOORD_0"
    );
}

#[test]
fn uv_set_overrides_the_normal_texture_and_leaves_primitives_without_that_set() {
    let dir = tempfile::tempdir().unwrap();
    let mut doc = triangle_gltf();
    let turned: [[f32; 2]; 3] = [[0.0, 0.0], [0.0, 1.0], [1.0, 0.0]];
    let second = add_accessor(&mut doc, bytemuck::cast_slice(&turned), 5126, 3, "VEC2");
    doc["images"] = json!([{ "uri": "missing.png" }]);
    doc["textures"] = json!([{ "source": 0 }]);
    doc["materials"] = json!([{ "normalTexture": { "index": 0 } }]);
    doc["meshes"][0]["primitives"] = json!([
        primitive(&[("TEXCOORD_1", second)], &[], Some(0)),
        primitive(&[], &[], Some(0)),
    ]);
    let (by_material, _) = run(dir.path(), &doc, &[]);
    let (overridden, stderr) = run(dir.path(), &doc, &["--uv-set", "1", "-q"]);
    let first = |written: &[Written]| written[0].1.as_ref().expect("computed")[0];
    assert_eq!(
        first(&by_material),
        [1.0, 0.0, 0.0, 1.0],
        "texCoord 0 by default"
    );
    // What the material gives when its normal texture names TEXCOORD_1.
    doc["materials"][0]["normalTexture"]["texCoord"] = 1.into();
    let (by_texcoord_1, _) = run(dir.path(), &doc, &[]);
    assert_eq!(first(&overridden), first(&by_texcoord_1));
    assert_ne!(first(&overridden), first(&by_material));
    assert_eq!(overridden[1].1, None, "no TEXCOORD_1: no TANGENT");
    assert!(
        stderr.contains("primitive 1: no TEXCOORD_1: left without TANGENT"),
        "{stderr}"
    );
}

#[test]
fn a_zero_normal_is_written_as_the_normal_tbn_used_and_the_tangents_do_not_change() {
    let dir = tempfile::tempdir().unwrap();
    let mut doc = triangle_gltf();
    let normals: [[f32; 3]; 3] = [[0.0, 0.0, 1.0], [0.0, 0.0, 0.0], [0.0, 0.0, 1.0]];
    let zero = add_accessor(&mut doc, bytemuck::cast_slice(&normals), 5126, 3, "VEC3");
    doc["meshes"][0]["primitives"] = json!([primitive(&[("NORMAL", zero)], &[], None)]);
    let (repaired, stderr) = run(dir.path(), &doc, &[]);
    assert_eq!(
        repaired[0].2,
        [[0.0, 0.0, 1.0]; 3],
        "the face normal replaces the zero one"
    );
    assert!(
        stderr.contains("1 zero or unusable normal(s) written"),
        "{stderr}"
    );
    let (plain, _) = run(dir.path(), &triangle_gltf(), &[]);
    assert_eq!(repaired[0].1, plain[0].1);
}

#[test]
fn compare_takes_the_primitives_with_tangents_on_both_sides_and_info_lists_every_attribute() {
    let dir = tempfile::tempdir().unwrap();
    let mut doc = triangle_gltf();
    let tangent = add_accessor(&mut doc, bytemuck::cast_slice(&AUTHORED), 5126, 3, "VEC4");
    // A second triangle's uvs on a line: zero UV area, though not zero area.
    let line: [[f32; 2]; 3] = [[0.0, 0.0], [0.5, 0.5], [1.0, 1.0]];
    let flat = add_accessor(&mut doc, bytemuck::cast_slice(&line), 5126, 3, "VEC2");
    doc["meshes"][0]["primitives"] = json!([
        primitive(&[("TANGENT", tangent)], &[], None),
        primitive(&[("TEXCOORD_0", flat)], &[], None)
    ]);
    std::fs::write(dir.path().join("a.gltf"), serde_json::to_vec(&doc).unwrap()).unwrap();
    let out = tbn_in(dir.path(), &["compare", "a.gltf", "a.gltf", "--json"]);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(report["primitives_compared"], 1);
    assert_eq!(report["corners"], 3);
    let skipped = report["not_compared"][0].as_str().unwrap();
    assert!(
        skipped.contains("primitive 1: no TANGENT in either file"),
        "{skipped}"
    );
    let out = tbn_in(dir.path(), &["info", "a.gltf", "--json"]);
    let info: Value = serde_json::from_slice(&out.stdout).unwrap();
    let first = &info["primitives"][0];
    assert!(
        first["attributes"]
            .as_array()
            .unwrap()
            .iter()
            .any(|a| a == "TANGENT"),
        "{first}"
    );
    assert_eq!(
        (
            first["zero_area_faces"].as_u64(),
            first["zero_uv_area_faces"].as_u64()
        ),
        (Some(0), Some(0))
    );
    let second = &info["primitives"][1];
    assert_eq!(second["zero_uv_area_faces"], 1, "{second}");
    assert_eq!(second["zero_area_faces"], 0);
    assert_eq!(second["degenerate_faces"], 1);
}

/// An authored TANGENT glTF refuses (VEC3, unsigned or integer components, a zero vector,
/// w = 0.5) is replaced by computed tangents, with a warning naming what was wrong, so the
/// output never fails the validator because of it.
#[test]
fn an_invalid_authored_tangent_is_replaced_with_a_warning_naming_why() {
    let dir = tempfile::tempdir().unwrap();
    let valid = run(dir.path(), &triangle_gltf(), &["-q"]).0[0]
        .1
        .clone()
        .unwrap();
    let zero: [[f32; 4]; 3] = [
        [0.0, 0.0, 0.0, 1.0],
        [0.0, 1.0, 0.0, 1.0],
        [0.0, 1.0, 0.0, 1.0],
    ];
    let half: [[f32; 4]; 3] = [[0.0, 1.0, 0.0, 0.5]; 3];
    let vec3: [[f32; 3]; 3] = [[0.0, 1.0, 0.0]; 3];
    let unsigned: [[u16; 4]; 3] = [[0, 65535, 0, 65535]; 3];
    let cases: [(&[u8], u32, &str, bool, &str); 5] = [
        (
            bytemuck::cast_slice(&zero),
            5126,
            "VEC4",
            false,
            "vertex 0 has length 0.0000",
        ),
        (
            bytemuck::cast_slice(&half),
            5126,
            "VEC4",
            false,
            "vertex 0 has w = 0.5",
        ),
        (
            bytemuck::cast_slice(&vec3),
            5126,
            "VEC3",
            false,
            "it is VEC3, not VEC4",
        ),
        (
            bytemuck::cast_slice(&unsigned),
            5123,
            "VEC4",
            true,
            "componentType 5123 normalized",
        ),
        (
            bytemuck::cast_slice(&unsigned),
            5123,
            "VEC4",
            false,
            "componentType 5123 is not",
        ),
    ];
    for (bytes, component_type, kind, normalized, why) in cases {
        let mut doc = triangle_gltf();
        let tangent = add_accessor(&mut doc, bytes, component_type, 3, kind);
        doc["accessors"][tangent]["normalized"] = normalized.into();
        doc["meshes"][0]["primitives"][0]["attributes"]["TANGENT"] = tangent.into();
        doc["extensionsUsed"] = json!(["KHR_mesh_quantization"]);
        doc["extensionsRequired"] = json!(["KHR_mesh_quantization"]);
        let (written, stderr) = run(dir.path(), &doc, &[]);
        assert!(stderr.contains(why), "{why}: {stderr}");
        assert!(stderr.contains("its TANGENT is invalid"), "{stderr}");
        assert_eq!(
            written[0].1.as_ref(),
            Some(&valid),
            "{why}: replaced by tbn's"
        );
        let report = fixtures::validate(&[dir.path().join("out.glb")]);
        if let Some(report) = report {
            assert_eq!(report[0].1, 0, "{why}: {:?}", report[0].2);
        }
    }
}

/// KHR_mesh_quantization allows normals only as floats or normalized signed bytes and shorts:
/// an unsigned normalized NORMAL is refused by name, one line, exit 2.
#[test]
fn an_unsigned_normalized_normal_is_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let mut doc = triangle_gltf();
    let normals: [[u8; 4]; 3] = [[0, 0, 255, 0]; 3];
    let normal = add_accessor(&mut doc, bytemuck::cast_slice(&normals), 5121, 3, "VEC3");
    doc["accessors"][normal]["normalized"] = true.into();
    let view = doc["accessors"][normal]["bufferView"].as_u64().unwrap() as usize;
    doc["bufferViews"][view]["byteStride"] = 4.into();
    doc["meshes"][0]["primitives"][0]["attributes"]["NORMAL"] = normal.into();
    doc["extensionsUsed"] = json!(["KHR_mesh_quantization"]);
    doc["extensionsRequired"] = json!(["KHR_mesh_quantization"]);
    std::fs::write(
        dir.path().join("in.gltf"),
        serde_json::to_vec(&doc).unwrap(),
    )
    .unwrap();
    let out = tbn_in(dir.path(), &["in.gltf", "out.glb", "--backend", "cpu"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("NORMAL: componentType 5121 normalized is not allowed for normals"),
        "{stderr}"
    );
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(!dir.path().join("out.glb").exists());
}

/// Primitives on the same accessors with different materials: with --only-normal-mapped each
/// gets what its own material asks for, and each one left out is named.
#[test]
fn only_normal_mapped_decides_per_primitive_even_on_shared_accessors() {
    let dir = tempfile::tempdir().unwrap();
    let mut doc = triangle_gltf();
    doc["images"] = json!([{ "uri": "data:image/png;base64,iVBORw0KGgo=" }]);
    doc["textures"] = json!([{ "source": 0 }]);
    doc["materials"] = json!([{ "normalTexture": { "index": 0 } }, {}]);
    doc["meshes"][0]["primitives"] = json!([
        primitive(&[], &[], Some(0)),
        primitive(&[], &[], Some(1)),
        primitive(&[], &[], Some(1)),
        primitive(&[], &[], None),
    ]);
    let (written, stderr) = run(dir.path(), &doc, &["--only-normal-mapped"]);
    assert!(
        written[0].0.contains(&"TANGENT".to_string()),
        "{:?}",
        written[0].0
    );
    for (k, primitive) in written.iter().enumerate().skip(1) {
        assert!(
            !primitive.0.contains(&"TANGENT".to_string()),
            "primitive {k}: {:?}",
            primitive.0
        );
        assert!(
            stderr.contains(&format!(
                "primitive {k}: no normal texture: left without TANGENT"
            )),
            "primitive {k}: {stderr}"
        );
    }
}
