//! `tbn preview`'s renderer on lavapipe under the validation layers: a generated mesh against a
//! stored image (regenerate with TBN_UPDATE_GOLDEN=1), and deliberately broken tangents showing
//! as different lighting.

mod fixtures;

mod common;

use tbn::gpu::preview::{self, Image, PreviewRequest};
use tbn::gpu::{Context, ContextOptions};

const GOLDEN: &str = "tests/golden/preview-torus.png";

/// A context with a graphics queue and the suite's validation, or `None` (said out loud).
fn context() -> Option<Context> {
    match Context::new(&ContextOptions {
        device: None,
        validation: common::validation(),
        graphics: true,
    }) {
        Ok(context) => Some(context),
        Err(e) => {
            if std::env::var("TBN_REQUIRE_GPU").is_ok_and(|v| v == "1") {
                panic!("TBN_REQUIRE_GPU=1 but no Vulkan device with graphics: {e}");
            }
            eprintln!("SKIPPED: no Vulkan device with graphics ({e})");
            None
        }
    }
}

fn render(context: &Context, mesh: &tbn::Mesh, tangents: &tbn::Tangents) -> Image {
    let vertices = preview::vertices(mesh, tangents);
    let image = preview::render(
        context,
        &PreviewRequest {
            vertices: &vertices,
            indices: &tangents.indices,
            normal_map: None,
            width: 256,
            height: 256,
            yaw_degrees: 35.0,
            pitch_degrees: 25.0,
        },
    )
    .unwrap();
    let messages = context.take_messages();
    assert!(messages.is_empty(), "validation: {messages:?}");
    image
}

fn decode(path: &str) -> Image {
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut rgba = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut rgba).unwrap();
    assert_eq!(info.color_type, png::ColorType::Rgba);
    Image {
        width: info.width,
        height: info.height,
        rgba,
    }
}

fn encode(path: &str, image: &Image) {
    let file = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let mut encoder = png::Encoder::new(file, image.width, image.height);
    encoder.set_color(png::ColorType::Rgba);
    encoder.set_depth(png::BitDepth::Eight);
    encoder
        .write_header()
        .unwrap()
        .write_image_data(&image.rgba)
        .unwrap();
}

/// Mean and largest per-channel difference over the quadrant (0..4, row-major) or all.
fn difference(a: &Image, b: &Image, quadrant: Option<u32>) -> (f64, u8) {
    assert_eq!((a.width, a.height), (b.width, b.height));
    let (mut sum, mut count, mut largest) = (0u64, 0u64, 0u8);
    for y in 0..a.height {
        for x in 0..a.width {
            let q = (x >= a.width / 2) as u32 + 2 * (y >= a.height / 2) as u32;
            if quadrant.is_some_and(|want| want != q) {
                continue;
            }
            let i = 4 * (y * a.width + x) as usize;
            for k in 0..3 {
                let d = a.rgba[i + k].abs_diff(b.rgba[i + k]);
                sum += d as u64;
                largest = largest.max(d);
                count += 1;
            }
        }
    }
    (sum as f64 / count as f64, largest)
}

#[test]
fn torus_matches_the_stored_image() {
    let Some(context) = context() else { return };
    let mesh = tbn::generate::mirrored_torus(48, 24);
    let tangents = tbn::Algorithm::Mikktspace
        .compute_cpu(&mesh, "torus")
        .unwrap();
    let image = render(&context, &mesh, &tangents);
    if std::env::var("TBN_UPDATE_GOLDEN").is_ok_and(|v| v == "1") {
        encode(GOLDEN, &image);
        eprintln!("wrote {GOLDEN}");
        return;
    }
    let stored = decode(GOLDEN);
    let (mean, largest) = difference(&image, &stored, None);
    eprintln!("against {GOLDEN}: mean difference {mean:.4}, largest {largest}");
    // Rasterisation is deterministic on one driver; the tolerance allows for another LLVM.
    assert!(
        mean < 0.5 && largest <= 24,
        "mean {mean}, largest {largest}"
    );
    // The same render twice is the same image.
    let again = render(&context, &mesh, &tangents);
    assert_eq!(image, again);
}

#[test]
fn broken_tangents_change_the_lighting() {
    let Some(context) = context() else { return };
    let mesh = tbn::generate::mirrored_torus(48, 24);
    let correct = tbn::Algorithm::Mikktspace
        .compute_cpu(&mesh, "torus")
        .unwrap();
    // Tangents turned 90 degrees about the normal: still unit and orthogonal, but wrong.
    let mut broken = correct.clone();
    let normals = tbn::normals::unit_normals(&mesh);
    for (t, &s) in broken.tangents.iter_mut().zip(&broken.source) {
        let n = glam::Vec3::from(normals[s as usize]);
        let turned = n.cross(glam::Vec3::new(t[0], t[1], t[2]));
        *t = [turned.x, turned.y, turned.z, t[3]];
    }
    let good = render(&context, &mesh, &correct);
    let bad = render(&context, &mesh, &broken);
    let (shaded_mean, _) = difference(&good, &bad, Some(0));
    let (w_mean, w_largest) = difference(&good, &bad, Some(2));
    eprintln!("shaded view: mean difference {shaded_mean:.3}; w view: {w_mean:.3}");
    assert!(
        shaded_mean > 2.0,
        "the lit view barely changed: {shaded_mean}"
    );
    assert_eq!(
        (w_mean, w_largest),
        (0.0, 0),
        "w did not change, nor may its view"
    );
}

/// `tbn preview` of a torus whose material's normal texture is `image` (a data URI), decoded.
fn preview_with_normal_map(
    dir: &std::path::Path,
    name: &str,
    image: Option<(&str, &[u8])>,
) -> Image {
    let generated = std::process::Command::new(fixtures::tbn_exe())
        .args(["generate", "torus", "t.gltf", "--triangles", "2000"])
        .current_dir(dir)
        .output()
        .unwrap();
    assert!(generated.status.success());
    let mut doc: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("t.gltf")).unwrap()).unwrap();
    if let Some((mime, bytes)) = image {
        use base64::Engine as _;
        let uri = format!(
            "data:{mime};base64,{}",
            base64::engine::general_purpose::STANDARD.encode(bytes)
        );
        doc["images"] = serde_json::json!([{ "uri": uri }]);
        doc["textures"] = serde_json::json!([{ "source": 0 }]);
        doc["materials"] = serde_json::json!([{ "normalTexture": { "index": 0 } }]);
        doc["meshes"][0]["primitives"][0]["material"] = 0.into();
    }
    let out = preview_document(dir, &doc, name);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    decode(dir.join(format!("{name}.png")).to_str().unwrap())
}

#[test]
fn a_jpeg_normal_map_lights_the_preview_as_the_same_png_does() {
    if context().is_none() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let side = 64u32;
    let rgb = stripes_rgb(side);
    let mut jpeg = Vec::new();
    jpeg_encoder::Encoder::new(&mut jpeg, 100)
        .encode(&rgb, side as u16, side as u16, jpeg_encoder::ColorType::Rgb)
        .unwrap();
    let png_bytes = stripes_png(side);
    let from_jpeg = preview_with_normal_map(dir.path(), "jpeg", Some(("image/jpeg", &jpeg)));
    let from_png = preview_with_normal_map(dir.path(), "png", Some(("image/png", &png_bytes)));
    let procedural = preview_with_normal_map(dir.path(), "none", None);
    // The lit view is quadrant 0; JPEG's loss moves it a little, another map a lot.
    let (same, _) = difference(&from_jpeg, &from_png, Some(0));
    let (other, _) = difference(&from_jpeg, &procedural, Some(0));
    assert!(
        same < 1.0 && other > 4.0 * same.max(0.25),
        "JPEG vs PNG {same}, vs procedural {other}"
    );
}

/// A normal map wider than the device's image limit (32768 x 2 against lavapipe's 16384) is
/// sampled at the preview's size instead of breaking `vkCreateImage`'s limit, with a warning;
/// the renderer refuses any image past the limit before a Vulkan call.
#[test]
fn images_are_checked_against_the_devices_limits() {
    if context().is_none() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let (width, height) = (32768u32, 2u32);
    let mut png_bytes = Vec::new();
    {
        let mut encoder = png::Encoder::new(&mut png_bytes, width, height);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        let rgb: Vec<u8> = (0..width * height).flat_map(|_| [128, 128, 255]).collect();
        encoder
            .write_header()
            .unwrap()
            .write_image_data(&rgb)
            .unwrap();
    }
    preview_with_normal_map(dir.path(), "wide", Some(("image/png", &png_bytes)));
    let out = std::process::Command::new(fixtures::tbn_exe())
        .args(["preview", "wide.gltf", "-o", "again.png", "--size", "64x64"])
        .current_dir(dir.path())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(stderr.contains("sampled at 4096x1"), "{stderr}");
    // The renderer itself refuses an image past the limit before any Vulkan call.
    let context = context().unwrap();
    let most = context.info().max_image_dimension_2d;
    let mesh = tbn::generate::mirrored_torus(12, 6);
    let tangents = tbn::Algorithm::Mikktspace
        .compute_cpu(&mesh, "torus")
        .unwrap();
    let vertices = preview::vertices(&mesh, &tangents);
    let wide = Image {
        width: most + 1,
        height: 1,
        rgba: vec![128; 4 * (most as usize + 1)],
    };
    let refused = preview::render(
        &context,
        &PreviewRequest {
            vertices: &vertices,
            indices: &tangents.indices,
            normal_map: Some(&wide),
            width: 64,
            height: 64,
            yaw_degrees: 0.0,
            pitch_degrees: 0.0,
        },
    );
    let Err(error) = refused else {
        panic!("a normal map past the limit was drawn")
    };
    let error = error.to_string();
    assert!(error.contains("maxImageDimension2D"), "{error}");
    assert!(context.take_messages().is_empty());
}

/// `preview` draws the scene as it is: each node that draws a mesh at its transform (here one
/// torus twice, side by side, and a third node outside the default scene that is not drawn).
#[test]
fn the_preview_places_each_instance_at_its_node() {
    if context().is_none() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    preview_with_normal_map(dir.path(), "one", None);
    let mut doc: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("one.gltf")).unwrap()).unwrap();
    doc["nodes"] = serde_json::json!([
        { "mesh": 0, "translation": [-1.5, 0, 0] },
        { "children": [2], "translation": [1.5, 0, 0] },
        { "mesh": 0, "rotation": [0, std::f32::consts::FRAC_1_SQRT_2, 0, std::f32::consts::FRAC_1_SQRT_2] },
        { "mesh": 0, "translation": [100, 0, 0] }
    ]);
    doc["scenes"] = serde_json::json!([{ "nodes": [0, 1] }]);
    doc["scene"] = 0.into();
    let out = preview_document(dir.path(), &doc, "two");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("in 2 placed primitive(s)"), "{stdout}");
    let (one, two) = (
        decode(dir.path().join("one.png").to_str().unwrap()),
        decode(dir.path().join("two.png").to_str().unwrap()),
    );
    assert!(
        difference(&one, &two, None).0 > 1.0,
        "the two instances change the picture"
    );
}

/// `tbn preview NAME.gltf -o NAME.png --size 256x256` in `dir` on `doc`, written there first.
fn preview_document(
    dir: &std::path::Path,
    doc: &serde_json::Value,
    name: &str,
) -> std::process::Output {
    std::fs::write(
        dir.join(format!("{name}.gltf")),
        serde_json::to_vec(doc).unwrap(),
    )
    .unwrap();
    std::process::Command::new(fixtures::tbn_exe())
        .args([
            "preview",
            &format!("{name}.gltf"),
            "-o",
            &format!("{name}.png"),
            "--size",
            "256x256",
        ])
        .current_dir(dir)
        .output()
        .unwrap()
}

/// Stripes of normals tilted left and right (`side` x `side`, 8-pixel stripes), RGB8.
fn stripes_rgb(side: u32) -> Vec<u8> {
    (0..side * side)
        .flat_map(|i| {
            if (i % side) / 8 % 2 == 0 {
                [200, 128, 200]
            } else {
                [56, 128, 200]
            }
        })
        .collect()
}

/// [`stripes_rgb`] as a PNG.
fn stripes_png(side: u32) -> Vec<u8> {
    let mut png_bytes = Vec::new();
    let mut encoder = png::Encoder::new(&mut png_bytes, side, side);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    encoder
        .write_header()
        .unwrap()
        .write_image_data(&stripes_rgb(side))
        .unwrap();
    png_bytes
}

/// Each primitive is lit with its own material's normal texture, with its scale and
/// KHR_texture_transform; a texture whose image only an extension gives falls back to the
/// procedural bump with a warning; EXT_mesh_gpu_instancing draws each instance.
#[test]
fn each_primitive_is_drawn_with_its_own_normal_texture() {
    if context().is_none() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let stripes = stripes_png(64);
    preview_with_normal_map(dir.path(), "one", Some(("image/png", &stripes)));
    let base: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("one.gltf")).unwrap()).unwrap();
    let preview = |name: &str, material: serde_json::Value| {
        let mut doc = base.clone();
        doc["materials"] = serde_json::json!([material]);
        let out = preview_document(dir.path(), &doc, name);
        assert!(out.status.success(), "{}", fixtures::stderr(&out));
        decode(dir.path().join(format!("{name}.png")).to_str().unwrap())
    };
    let plain = preview(
        "plain",
        serde_json::json!({ "normalTexture": { "index": 0 } }),
    );
    let flat = preview(
        "flat",
        serde_json::json!({ "normalTexture": { "index": 0, "scale": 0.0 } }),
    );
    let moved = preview(
        "moved",
        serde_json::json!({ "normalTexture": { "index": 0, "extensions": {
            "KHR_texture_transform": { "offset": [0.0625, 0.0], "scale": [1.0, 1.0] } } } }),
    );
    let elsewhere = tempfile::tempdir().unwrap();
    let procedural = preview_with_normal_map(elsewhere.path(), "none", None);
    let (scaled, _) = difference(&plain, &flat, Some(0));
    let (shifted, _) = difference(&plain, &moved, Some(0));
    let (flat_vs_bump, _) = difference(&flat, &procedural, Some(0));
    assert!(
        scaled > 1.0 && shifted > 1.0 && flat_vs_bump > 1.0,
        "scale 0 {scaled}, offset {shifted}, flat against the bump {flat_vs_bump}"
    );

    // Two meshes on the same accessors: one with the stripes, one whose texture is WebP only;
    // the first drawn by a node with three GPU instances.
    let mut doc = base.clone();
    let primitive = doc["meshes"][0]["primitives"][0].clone();
    let mut other = primitive.clone();
    other["material"] = 1.into();
    doc["meshes"] = serde_json::json!([{ "primitives": [primitive] }, { "primitives": [other] }]);
    doc["materials"] = serde_json::json!([
        { "normalTexture": { "index": 0 } },
        { "normalTexture": { "index": 1 } }
    ]);
    doc["textures"] = serde_json::json!([
        { "source": 0 },
        { "extensions": { "EXT_texture_webp": { "source": 0 } } }
    ]);
    doc["extensionsUsed"] = serde_json::json!(["EXT_mesh_gpu_instancing", "EXT_texture_webp"]);
    let translations: Vec<f32> = vec![-3.0, 0.0, 0.0, 0.0, 0.0, 0.0, 3.0, 0.0, 0.0];
    use base64::Engine as _;
    let uri = format!(
        "data:application/octet-stream;base64,{}",
        base64::engine::general_purpose::STANDARD.encode(bytemuck::cast_slice(&translations))
    );
    let buffer = doc["buffers"].as_array().unwrap().len();
    doc["buffers"]
        .as_array_mut()
        .unwrap()
        .push(serde_json::json!({ "byteLength": 36, "uri": uri }));
    let view = doc["bufferViews"].as_array().unwrap().len();
    doc["bufferViews"]
        .as_array_mut()
        .unwrap()
        .push(serde_json::json!({ "buffer": buffer, "byteLength": 36 }));
    let accessor = doc["accessors"].as_array().unwrap().len();
    doc["accessors"].as_array_mut().unwrap().push(
        serde_json::json!({ "bufferView": view, "componentType": 5126, "count": 3, "type": "VEC3" }),
    );
    doc["nodes"] = serde_json::json!([
        { "mesh": 0, "extensions": { "EXT_mesh_gpu_instancing": { "attributes": { "TRANSLATION": accessor } } } },
        { "mesh": 1, "translation": [0, 3, 0] }
    ]);
    doc["scenes"] = serde_json::json!([{ "nodes": [0, 1] }]);
    doc["scene"] = 0.into();
    let out = preview_document(dir.path(), &doc, "two");
    let (stdout, stderr) = (String::from_utf8_lossy(&out.stdout), fixtures::stderr(&out));
    assert!(out.status.success(), "{stderr}");
    assert!(stdout.contains("in 4 placed primitive(s)"), "{stdout}");
    assert!(
        stdout.contains("the file's on 1 primitive(s), procedural on 1"),
        "{stdout}"
    );
    assert!(
        stderr.contains("only in an extension (EXT_texture_webp)")
            && stderr.contains("procedural bump"),
        "{stderr}"
    );
}
