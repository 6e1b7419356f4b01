//! OBJ as exporters write it, through the real binary: MTL and OBJ files that are not UTF-8,
//! `vn` lines that are not unit length, and the material's texture maps. Each case writes its
//! own files and checks the output with the Khronos validator where it is installed.

mod fixtures;

use fixtures::tbn_in;
use serde_json::Value;
use std::path::Path;

/// A unit quad in z = 0 with uvs, its normals `normal` (one `vn` for all corners).
fn quad_obj(mtl: Option<&str>, material: Option<&str>, normal: [f32; 3]) -> String {
    let mut text = String::new();
    if let Some(mtl) = mtl {
        text.push_str(&format!("mtllib {mtl}\n"));
    }
    text.push_str("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n");
    text.push_str(&format!("vn {} {} {}\n", normal[0], normal[1], normal[2]));
    if let Some(material) = material {
        text.push_str(&format!("usemtl {material}\n"));
    }
    text.push_str("f 1/1/1 2/2/1 3/3/1 4/4/1\n");
    text
}

/// Runs `tbn in.obj out.gltf`; returns the output's JSON and stderr.
fn convert(dir: &Path) -> (Value, String) {
    let out = tbn_in(dir, &["in.obj", "out.gltf", "--backend", "cpu"]);
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "{stderr}");
    let json = serde_json::from_slice(&std::fs::read(dir.join("out.gltf")).unwrap()).unwrap();
    if let Some(report) = fixtures::validate(&[dir.join("out.gltf")]) {
        assert_eq!(report[0].1, 0, "validator: {:?}", report[0].2);
    }
    (json, stderr)
}

/// A Latin-1 MTL (3ds Max's Max2Mtl writes one) and a Latin-1 OBJ: read, names converted to
/// UTF-8, with a warning each.
#[test]
fn latin1_mtl_and_obj_files_are_read_with_their_names_converted() {
    let dir = tempfile::tempdir().unwrap();
    let mut mtl = b"newmtl Terrain".to_vec();
    mtl.extend_from_slice(b"d\xe6k\nKd 0.5 0.5 0.5\n");
    std::fs::write(dir.path().join("in.mtl"), &mtl).unwrap();
    let mut obj = b"o D\xe6k\n".to_vec();
    obj.extend_from_slice(quad_obj(Some("in.mtl"), None, [0.0, 0.0, 1.0]).as_bytes());
    obj.extend_from_slice(b"usemtl Terraind\xe6k\nf 1/1/1 3/3/1 4/4/1\n");
    std::fs::write(dir.path().join("in.obj"), &obj).unwrap();
    let (json, stderr) = convert(dir.path());
    assert_eq!(
        json["materials"][0]["name"], "Terraindæk",
        "{}",
        json["materials"]
    );
    assert!(
        stderr.contains("mtllib 'in.mtl' is not UTF-8: read as Latin-1"),
        "{stderr}"
    );
    assert!(stderr.contains("the OBJ file is not UTF-8"), "{stderr}");
    let names: Vec<&str> = json["meshes"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|m| m["name"].as_str())
        .collect();
    assert!(names.contains(&"Dæk"), "{names:?}");
}

/// `vn` lines of length 2 are written normalised (glTF requires unit normals), with a warning.
#[test]
fn non_unit_obj_normals_are_written_normalised() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("in.obj"),
        quad_obj(None, None, [0.0, 0.0, 2.0]),
    )
    .unwrap();
    let (json, stderr) = convert(dir.path());
    assert!(
        stderr.contains("normals were not unit length: written normalised"),
        "{stderr}"
    );
    let _ = json;
    let scene = tbn_formats::load(&dir.path().join("out.gltf"), &Default::default()).unwrap();
    let normals = scene.primitives[0].mesh.normals.as_ref().unwrap();
    assert!(normals.iter().all(|n| *n == [0.0, 0.0, 1.0]), "{normals:?}");
}

/// A PNG of `w` x `h` pixels, RGB or grayscale.
fn png(rgb: bool) -> Vec<u8> {
    let mut bytes = Vec::new();
    let mut encoder = png::Encoder::new(&mut bytes, 4, 4);
    encoder.set_color(if rgb {
        png::ColorType::Rgb
    } else {
        png::ColorType::Grayscale
    });
    encoder.set_depth(png::BitDepth::Eight);
    let pixels = vec![128u8; if rgb { 48 } else { 16 }];
    encoder
        .write_header()
        .unwrap()
        .write_image_data(&pixels)
        .unwrap();
    bytes
}

/// The maps of an MTL reach the glTF material: map_Kd the base colour texture, a colour
/// bump map (with -bm) the normal texture with that scale, images embedded; a grayscale bump
/// map is a height map and left out with a warning, as are maps glTF has no place for. The
/// normal-mapped material's primitive gets tangents under --only-normal-mapped.
#[test]
fn mtl_texture_maps_become_the_materials_textures() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("albedo.png"), png(true)).unwrap();
    std::fs::write(dir.path().join("normal map.png"), png(true)).unwrap();
    std::fs::write(dir.path().join("height.png"), png(false)).unwrap();
    std::fs::write(
        dir.path().join("in.mtl"),
        "newmtl mapped\nKd 1 1 1\nmap_Kd albedo.png\nmap_Bump -bm 0.5 normal map.png\nmap_Ks spec.png\n\
         newmtl height\nbump height.png\n",
    )
    .unwrap();
    let mut obj = quad_obj(Some("in.mtl"), Some("mapped"), [0.0, 0.0, 1.0]);
    obj.push_str("o second\nusemtl height\nf 1/1/1 3/3/1 4/4/1\n");
    std::fs::write(dir.path().join("in.obj"), obj).unwrap();
    let (json, stderr) = convert(dir.path());
    let mapped = &json["materials"][0];
    assert_eq!(mapped["normalTexture"]["scale"], 0.5, "{mapped}");
    let base = mapped["pbrMetallicRoughness"]["baseColorTexture"]["index"]
        .as_u64()
        .unwrap();
    let normal = mapped["normalTexture"]["index"].as_u64().unwrap();
    assert_ne!(base, normal);
    for texture in [base, normal] {
        let image = &json["images"][json["textures"][texture as usize]["source"]
            .as_u64()
            .unwrap() as usize];
        assert_eq!(image["mimeType"], "image/png", "embedded: {image}");
    }
    assert!(
        json["materials"][1].get("normalTexture").is_none(),
        "{}",
        json["materials"][1]
    );
    assert!(
        stderr.contains("bump map 'height.png' is a grayscale height map"),
        "{stderr}"
    );
    assert!(
        stderr.contains("material 'mapped': map_Ks not carried over"),
        "{stderr}"
    );
    let out = tbn_in(
        dir.path(),
        &[
            "in.obj",
            "only.glb",
            "--backend",
            "cpu",
            "--only-normal-mapped",
        ],
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(
        stderr.contains("object 'second': no normal texture: left without TANGENT"),
        "{stderr}"
    );
}
