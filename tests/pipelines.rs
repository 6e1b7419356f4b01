//! Real files as real pipelines leave them: glTF-Transform's quantize and meshopt (with its
//! filters) applied to the corpus's glTF files (`tests/pipelines.mjs`). For each: tbn's output
//! has no validator error its input lacked, every attribute but TANGENT is the input's corner by
//! corner, and the tangents are those of the same file decoded to float first (within 0.01
//! degrees, w identical). Needs `npm ci` (glTF-Transform and the validator); without it the
//! test says SKIPPED, and fails when TBN_REQUIRE_VALIDATOR=1.

mod fixtures;

use fixtures::{corner_elements, tbn_in, validate};
use std::path::{Path, PathBuf};
use std::process::Command;

/// Runs tbn (CPU, computing every primitive) on `input`, writing `output`.
fn run_tbn(dir: &Path, input: &Path, output: &str) -> PathBuf {
    run_tbn_with(dir, input, output, &["--overwrite"])
}

/// Runs tbn (CPU) on `input` with `options`, writing `output`.
fn run_tbn_with(dir: &Path, input: &Path, output: &str, options: &[&str]) -> PathBuf {
    let mut args = vec![input.to_str().unwrap(), output, "--backend", "cpu"];
    args.extend_from_slice(options);
    let out = tbn_in(dir, &args);
    assert!(
        out.status.success(),
        "{}: {}",
        input.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    dir.join(output)
}

/// The tangents of every primitive, per corner.
fn corner_tangents(path: &Path) -> Vec<Vec<[f32; 4]>> {
    let scene = tbn_formats::load(path, &Default::default()).unwrap();
    scene
        .primitives
        .iter()
        .map(|p| {
            let tangents = p.tangents.as_ref().expect("tbn wrote a TANGENT");
            p.mesh
                .indices
                .iter()
                .map(|&v| tangents[v as usize])
                .collect()
        })
        .collect()
}

fn errors(file: &Path) -> Option<u64> {
    validate(&[file.to_path_buf()]).map(|reports| reports[0].1)
}

#[test]
fn quantized_and_meshopt_compressed_files_keep_their_attributes_and_match_float() {
    let dir = tempfile::tempdir().unwrap();
    let corpus = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data");
    let inputs: Vec<PathBuf> = [
        "NormalTangentTest/NormalTangentTest.glb",
        "NormalTangentMirrorTest/NormalTangentMirrorTest.glb",
        "mikktspace-wasm-cube/cube.glb",
    ]
    .iter()
    .map(|name| corpus.join(name))
    .collect();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/pipelines.mjs");
    let made = Command::new("node")
        .arg(&script)
        .arg(dir.path())
        .args(&inputs)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output();
    let required = std::env::var("TBN_REQUIRE_VALIDATOR").is_ok_and(|v| v == "1");
    match made {
        Ok(out) if out.status.success() => {}
        other if !required => {
            eprintln!("SKIPPED: glTF-Transform unavailable (run npm ci): {other:?}");
            return;
        }
        other => panic!("glTF-Transform is required (TBN_REQUIRE_VALIDATOR=1): {other:?}"),
    }
    let mut checked = 0;
    for input in &inputs {
        let name = input.file_stem().unwrap().to_str().unwrap();
        for variant in ["quantize", "meshopt"] {
            let file = dir.path().join(format!("{name}-{variant}.glb"));
            let float = dir.path().join(format!("{name}-{variant}-float.glb"));
            let out = run_tbn(dir.path(), &file, &format!("out-{name}-{variant}.glb"));
            let out_float = run_tbn(
                dir.path(),
                &float,
                &format!("out-{name}-{variant}-float.glb"),
            );
            let here = format!("{name} {variant}");
            if let (Some(before), Some(after)) = (errors(&file), errors(&out)) {
                assert!(
                    after <= before,
                    "{here}: {after} validator errors, {before} in the input"
                );
            }
            assert_eq!(corner_elements(&out), corner_elements(&file), "{here}");
            let (tangents, reference) = (corner_tangents(&out), corner_tangents(&out_float));
            assert_eq!(tangents.len(), reference.len(), "{here}");
            for (primitive, (ours, theirs)) in tangents.iter().zip(&reference).enumerate() {
                assert_eq!(ours.len(), theirs.len(), "{here}");
                for (corner, (a, b)) in ours.iter().zip(theirs).enumerate() {
                    let angle = tbn::angle_degrees(*a, *b);
                    assert!(
                        angle <= 0.01 && a[3] == b[3],
                        "{here}: primitive {primitive} corner {corner}: {a:?} against {b:?} ({angle} degrees)"
                    );
                }
            }
            if variant == "meshopt" {
                compressed_as_the_input(dir.path(), &file, &out, &here);
            }
            checked += 1;
        }
    }
    assert_eq!(checked, 6);
}

/// The meshopt stream of every bufferView of `json` (`None` for a plain view).
fn streams(json: &serde_json::Value) -> Vec<Option<serde_json::Value>> {
    json["bufferViews"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| {
            v["extensions"]["EXT_meshopt_compression"]
                .as_object()
                .cloned()
                .map(Into::into)
        })
        .collect()
}

/// The encoded bytes of a meshopt stream in a `.glb`'s BIN chunk.
fn stream_bytes(glb: &[u8], stream: &serde_json::Value) -> Vec<u8> {
    let json_length = u32::from_le_bytes(glb[12..16].try_into().unwrap()) as usize;
    let bin = &glb[20 + json_length + 8..];
    let start = stream["byteOffset"].as_u64().unwrap_or(0) as usize;
    bin[start..start + stream["byteLength"].as_u64().unwrap() as usize].to_vec()
}

/// `out` (tbn on the meshopt-compressed `input`) is compressed as the input was: every stream of
/// its primitives (TANGENT too) is an EXT_meshopt_compression view, in the input's mode and,
/// for attributes kept as they were, its filter; it decodes to what `--uncompressed` writes
/// and is smaller. Without `--overwrite` the primitives keep their TANGENT and are written
/// untouched: every compressed stream is then the input's, byte for byte (checked on the
/// files that have a TANGENT).
fn compressed_as_the_input(dir: &Path, input: &Path, out: &Path, here: &str) {
    let plain = run_tbn_with(
        dir,
        input,
        &format!("plain-{}", out.file_name().unwrap().to_str().unwrap()),
        &["--overwrite", "--uncompressed"],
    );
    let (json_in, json_out) = (fixtures::glb_json(input), fixtures::glb_json(out));
    for list in ["extensionsUsed", "extensionsRequired"] {
        let names = json_out[list].as_array().unwrap();
        assert!(
            names.iter().any(|n| n == "EXT_meshopt_compression"),
            "{here}: {list} {names:?}"
        );
    }
    assert!(fixtures::glb_json(&plain)["extensionsUsed"]
        .as_array()
        .is_none_or(|names| !names.iter().any(|n| n == "EXT_meshopt_compression")));
    let (streams_in, streams_out) = (streams(&json_in), streams(&json_out));
    let filter_of =
        |json: &serde_json::Value, streams: &[Option<serde_json::Value>], semantic: &str| {
            let accessor = json["meshes"][0]["primitives"][0]["attributes"][semantic]
                .as_u64()
                .unwrap();
            let view = json["accessors"][accessor as usize]["bufferView"]
                .as_u64()
                .unwrap();
            let stream = streams[view as usize]
                .clone()
                .unwrap_or_else(|| panic!("{here}: {semantic} is not compressed"));
            (stream["mode"].clone(), stream["filter"].clone())
        };
    for semantic in ["POSITION", "NORMAL", "TEXCOORD_0", "TANGENT"] {
        let ours = filter_of(&json_out, &streams_out, semantic);
        assert_eq!(ours.0, "ATTRIBUTES", "{here}: {semantic}");
        if semantic != "TANGENT" {
            assert_eq!(
                ours,
                filter_of(&json_in, &streams_in, semantic),
                "{here}: {semantic}"
            );
        }
    }
    let indices = json_out["meshes"][0]["primitives"][0]["indices"]
        .as_u64()
        .unwrap();
    let view = json_out["accessors"][indices as usize]["bufferView"]
        .as_u64()
        .unwrap();
    // TRIANGLES where meshoptimizer's triangle codec keeps the corner order, INDICES otherwise.
    let mode = &streams_out[view as usize].as_ref().unwrap()["mode"];
    assert!(mode == "TRIANGLES" || mode == "INDICES", "{here}: {mode}");
    assert_eq!(corner_elements(out), corner_elements(&plain), "{here}");
    assert_eq!(corner_tangents(out), corner_tangents(&plain), "{here}");
    // Smaller, where there is enough geometry for the codecs' headers not to matter.
    let size = |p: &Path| std::fs::metadata(p).unwrap().len();
    let vertices = json_out["accessors"][0]["count"].as_u64().unwrap();
    assert!(
        vertices < 1000 || size(out) < size(&plain),
        "{here}: {} bytes compressed, {} plain",
        size(out),
        size(&plain)
    );

    if json_in["meshes"][0]["primitives"][0]["attributes"]
        .get("TANGENT")
        .is_none()
    {
        return;
    }
    let kept = run_tbn_with(
        dir,
        input,
        &format!("kept-{}", out.file_name().unwrap().to_str().unwrap()),
        &[],
    );
    let (glb_in, glb_kept) = (std::fs::read(input).unwrap(), std::fs::read(&kept).unwrap());
    let encoded = |glb: &[u8], streams: &[Option<serde_json::Value>]| -> Vec<Vec<u8>> {
        let mut all: Vec<Vec<u8>> = streams
            .iter()
            .flatten()
            .map(|s| stream_bytes(glb, s))
            .collect();
        all.sort();
        all
    };
    let kept_streams = streams(&fixtures::glb_json(&kept));
    let (ours, theirs) = (
        encoded(&glb_kept, &kept_streams),
        encoded(&glb_in, &streams_in),
    );
    assert!(!theirs.is_empty(), "{here}: nothing compressed");
    assert!(
        ours == theirs,
        "{here}: the kept streams are not the input's"
    );
    assert_eq!(corner_elements(&kept), corner_elements(input), "{here}");
}

/// Whether accessor `accessor` of `json` reads an EXT_meshopt_compression bufferView.
fn compressed(json: &serde_json::Value, accessor: &serde_json::Value) -> bool {
    let view = json["accessors"][accessor.as_u64().unwrap() as usize]["bufferView"]
        .as_u64()
        .unwrap();
    json["bufferViews"][view as usize]["extensions"]
        .get("EXT_meshopt_compression")
        .is_some()
}

/// A torus with a morph target and an animation of its weight, as a `.glb`.
fn morphing_torus(dir: &Path) -> PathBuf {
    fixtures::generate_torus(dir, "torus.glb", 2000);
    let glb = std::fs::read(dir.join("torus.glb")).unwrap();
    let mut json = fixtures::glb_json(&dir.join("torus.glb"));
    let json_length = u32::from_le_bytes(glb[12..16].try_into().unwrap()) as usize;
    let mut bin = glb[20 + json_length + 8..].to_vec();
    let scene = tbn_formats::load(&dir.join("torus.glb"), &Default::default()).unwrap();
    let mesh = &scene.primitives[0].mesh;
    let normals = mesh.normals.as_ref().unwrap();
    let displacements: Vec<[f32; 3]> = mesh
        .positions
        .iter()
        .zip(normals)
        .map(|(p, n)| {
            let s = 0.1 * (3.0 * p[0]).sin();
            [n[0] * s, n[1] * s, n[2] * s]
        })
        .collect();
    let mut push = |bytes: &[u8], json: &mut serde_json::Value| -> usize {
        while bin.len() % 4 != 0 {
            bin.push(0);
        }
        let views = json["bufferViews"].as_array_mut().unwrap();
        views.push(
            serde_json::json!({ "buffer": 0, "byteOffset": bin.len(), "byteLength": bytes.len() }),
        );
        bin.extend_from_slice(bytes);
        views.len() - 1
    };
    let (low, high) = displacements
        .iter()
        .fold(([f32::MAX; 3], [f32::MIN; 3]), |(l, h), d| {
            (
                [l[0].min(d[0]), l[1].min(d[1]), l[2].min(d[2])],
                [h[0].max(d[0]), h[1].max(d[1]), h[2].max(d[2])],
            )
        });
    let target_view = push(bytemuck::cast_slice(&displacements), &mut json);
    let times_view = push(bytemuck::cast_slice(&[0f32, 1.0]), &mut json);
    let weights_view = push(bytemuck::cast_slice(&[0f32, 1.0]), &mut json);
    let accessors = json["accessors"].as_array_mut().unwrap();
    let first = accessors.len();
    accessors.extend([
        serde_json::json!({ "bufferView": target_view, "componentType": 5126, "count": displacements.len(), "type": "VEC3", "min": low, "max": high }),
        serde_json::json!({ "bufferView": times_view, "componentType": 5126, "count": 2, "type": "SCALAR", "min": [0.0], "max": [1.0] }),
        serde_json::json!({ "bufferView": weights_view, "componentType": 5126, "count": 2, "type": "SCALAR" }),
    ]);
    json["meshes"][0]["primitives"][0]["targets"] = serde_json::json!([{ "POSITION": first }]);
    json["meshes"][0]["weights"] = serde_json::json!([0.5]);
    json["animations"] = serde_json::json!([{
        "samplers": [{ "input": first + 1, "output": first + 2 }],
        "channels": [{ "sampler": 0, "target": { "node": 0, "path": "weights" } }]
    }]);
    json["buffers"][0]["byteLength"] = bin.len().into();
    let path = dir.join("morphing.glb");
    std::fs::write(&path, fixtures::glb(&json, &bin)).unwrap();
    path
}

/// A meshopt-compressed file with a morph target and an animation: compressed out as it came,
/// the target's TANGENT displacements too, every attribute, target and animation stream
/// decoding to what `--uncompressed` writes, with no validator error the input lacks.
#[test]
fn compressed_morph_targets_and_animations_stay_compressed() {
    let dir = tempfile::tempdir().unwrap();
    let input = morphing_torus(dir.path());
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/pipelines.mjs");
    let made = Command::new("node")
        .arg(&script)
        .arg(dir.path())
        .arg(&input)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output();
    match made {
        Ok(out) if out.status.success() => {}
        other if std::env::var("TBN_REQUIRE_VALIDATOR").is_ok_and(|v| v == "1") => {
            panic!("glTF-Transform is required (TBN_REQUIRE_VALIDATOR=1): {other:?}")
        }
        other => {
            eprintln!("SKIPPED: glTF-Transform unavailable (run npm ci): {other:?}");
            return;
        }
    }
    let file = dir.path().join("morphing-meshopt.glb");
    let out = run_tbn(dir.path(), &file, "out.glb");
    let plain = run_tbn_with(
        dir.path(),
        &file,
        "plain.glb",
        &["--overwrite", "--uncompressed"],
    );
    let json = fixtures::glb_json(&out);
    let primitive = &json["meshes"][0]["primitives"][0];
    assert!(compressed(&json, &primitive["targets"][0]["POSITION"]));
    assert!(compressed(&json, &primitive["targets"][0]["TANGENT"]));
    let input_json = fixtures::glb_json(&file);
    let output = &json["animations"][0]["samplers"][0]["output"];
    let input_output = &input_json["animations"][0]["samplers"][0]["output"];
    assert_eq!(
        compressed(&json, output),
        compressed(&input_json, input_output),
        "the animation stream is kept as it came"
    );
    assert_eq!(corner_elements(&out), corner_elements(&plain));
    let targets = |path: &Path| {
        let scene = tbn_formats::load(path, &Default::default()).unwrap();
        scene.primitives[0]
            .targets
            .iter()
            .map(|t| {
                t.iter()
                    .map(|a| (a.semantic.clone(), a.data.clone()))
                    .collect::<Vec<_>>()
            })
            .collect::<Vec<_>>()
    };
    assert_eq!(targets(&out), targets(&plain));
    if let (Some(before), Some(after)) = (errors(&file), errors(&out)) {
        assert!(
            after <= before,
            "{after} validator errors, {before} in the input"
        );
    }
}
