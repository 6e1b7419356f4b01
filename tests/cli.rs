//! The real `tbn` binary: success paths, `info`, `devices`, `--json`, `--verify`, and bad inputs
//! from docs/robustness.md (each: exit 2, one line naming the problem, no panic, no
//! output or temporary file).

mod common;
mod fixtures;

use fixtures::*;
use serde_json::{json, Value};
use std::path::Path;
use std::process::{Command, Output};

/// (file name, contents, words the one-line message must contain)
fn bad_inputs() -> Vec<(&'static str, Vec<u8>, &'static str)> {
    let base = triangle_gltf();
    let mut truncated = glb(&base, &[]);
    truncated.truncate(10);
    let mut lying = glb(&base, &[]);
    lying[8..12].copy_from_slice(&9999u32.to_le_bytes());
    vec![
        ("empty.obj", b"".to_vec(), "no faces"),
        (
            "comments.obj",
            b"# nothing here\n# at all\n".to_vec(),
            "no faces",
        ),
        (
            "index-zero.obj",
            b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n".to_vec(),
            "malformed OBJ",
        ),
        (
            "negative.obj",
            b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf -5 -6 -7\n".to_vec(),
            "malformed OBJ",
        ),
        (
            "beyond.obj",
            b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n".to_vec(),
            "malformed OBJ",
        ),
        (
            "beyond-u32.obj",
            b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 99999999999\n".to_vec(),
            "malformed OBJ",
        ),
        (
            "texcoord.obj",
            b"v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1/9 2/9 3/9\n".to_vec(),
            "malformed OBJ",
        ),
        (
            "negative-vt.obj",
            b"v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 1\nf 1/-12 2/2 3/2\n".to_vec(),
            "malformed OBJ",
        ),
        (
            "nan.obj",
            b"v nan 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n".to_vec(),
            "not finite",
        ),
        (
            "inf.obj",
            b"v inf 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n".to_vec(),
            "not finite",
        ),
        (
            "overflow.obj",
            b"v 1e39 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n".to_vec(),
            "not finite",
        ),
        (
            "two-corners.obj",
            b"v 0 0 0\nv 1 0 0\nf 1 2\n".to_vec(),
            "no faces",
        ),
        (
            "escape-mtl.obj",
            format!("mtllib ../../etc/passwd\n{CUBE_OBJ}").into_bytes(),
            "inside the input's folder",
        ),
        (
            "dev-zero-mtl.obj",
            format!("mtllib /dev/zero\n{CUBE_OBJ}").into_bytes(),
            "inside the input's folder",
        ),
        ("mesh.stl", b"solid x\n".to_vec(), "unknown file type"),
        (
            "broken.gltf",
            b"{ \"asset\": ".to_vec(),
            "invalid glTF JSON",
        ),
        (
            "dangling.gltf",
            with(base.clone(), |v| {
                v["meshes"][0]["primitives"][0]["attributes"]["POSITION"] = 99.into()
            }),
            "invalid glTF",
        ),
        (
            "dangling-view.gltf",
            with(base.clone(), |v| {
                v["accessors"][0]["bufferView"] = 42.into()
            }),
            "invalid glTF",
        ),
        (
            "escape.gltf",
            with(base.clone(), |v| {
                v["buffers"][0]["uri"] = "../../etc/passwd".into()
            }),
            "inside the input's folder",
        ),
        (
            "file-uri.gltf",
            with(base.clone(), |v| {
                v["buffers"][0]["uri"] = "file:///etc/passwd".into()
            }),
            "inside the input's folder",
        ),
        (
            "absolute.gltf",
            with(base.clone(), |v| {
                v["buffers"][0]["uri"] = "/dev/zero".into()
            }),
            "inside the input's folder",
        ),
        (
            "percent.gltf",
            with(base.clone(), |v| v["buffers"][0]["uri"] = "%FF.bin".into()),
            "percent-encoded",
        ),
        (
            "past-buffer.gltf",
            with(base.clone(), |v| {
                v["bufferViews"][2]["byteLength"] = 4000.into()
            }),
            "run past buffer",
        ),
        (
            "wrong-type.gltf",
            with(base.clone(), |v| v["accessors"][0]["type"] = "VEC2".into()),
            "VEC3 is required",
        ),
        (
            "wrong-component.gltf",
            with(base.clone(), |v| {
                v["accessors"][3]["componentType"] = 5126.into()
            }),
            "not an index type",
        ),
        (
            "count-zero.gltf",
            with(base.clone(), |v| v["accessors"][1]["count"] = 0.into()),
            "count is 0",
        ),
        (
            "count-huge.gltf",
            with(base.clone(), |v| {
                v["accessors"][1]["count"] = (1u64 << 62).into()
            }),
            "exceeds the limit",
        ),
        (
            "index-range.gltf",
            with(base.clone(), |v| v["accessors"][3]["byteOffset"] = 0.into())
                .into_iter()
                .collect::<Vec<u8>>()
                .pipe_index_range(),
            "only 3 vertices",
        ),
        (
            "not-multiple.gltf",
            with(base.clone(), |v| {
                v["accessors"][3]["count"] = 2.into();
            }),
            "not a multiple of 3",
        ),
        (
            "mismatch.gltf",
            with(base.clone(), |v| v["accessors"][1]["count"] = 2.into()),
            "elements but POSITION has",
        ),
        (
            "draco.gltf",
            with(base.clone(), |v| {
                v["extensionsUsed"] = json!(["KHR_draco_mesh_compression"]);
                v["extensionsRequired"] = json!(["KHR_draco_mesh_compression"]);
            }),
            "cannot decode",
        ),
        (
            "version.gltf",
            with(base.clone(), |v| v["asset"]["version"] = "1.0".into()),
            "glTF 2.x",
        ),
        (
            "no-triangles.gltf",
            with(base.clone(), |v| {
                v["meshes"][0]["primitives"][0]["mode"] = 1.into()
            }),
            "no triangle primitives",
        ),
        (
            "truncated.glb",
            truncated,
            "shorter than the 12-byte header",
        ),
        ("lying.glb", lying, "header says 9999 bytes"),
        ("nan-tangent.gltf", nan_tangent(), "not finite"),
        (
            "short-v.obj",
            b"v 1 2\nv 1 0 0\nv 0 1 0\nf 1 2 3\n".to_vec(),
            "malformed OBJ",
        ),
        (
            "bad-vt.obj",
            b"v 0 0 0\nv 1 0 0\nv 0 1 0\nvt abc def\nf 1/1 2/1 3/1\n".to_vec(),
            "malformed OBJ",
        ),
        (
            "garbage-face.obj",
            b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 \xff\xfe\n".to_vec(),
            "malformed OBJ",
        ),
        (
            "meshopt-garbage.gltf",
            with(base.clone(), |v| {
                v["extensionsUsed"] = json!(["EXT_meshopt_compression"]);
                v["extensionsRequired"] = json!(["EXT_meshopt_compression"]);
                // The positions' view claims to be compressed; its bytes are not a stream.
                v["bufferViews"][0]["extensions"] = json!({ "EXT_meshopt_compression": {
                    "buffer": 0, "byteOffset": 0, "byteLength": 36, "byteStride": 12,
                    "count": 3, "mode": "ATTRIBUTES" } });
            }),
            "does not decode",
        ),
        (
            "animation-sampler-past-the-accessors.gltf",
            with(base.clone(), |v| {
                v["animations"] = json!([{
                    "channels": [{ "sampler": 0, "target": { "node": 0, "path": "translation" } }],
                    "samplers": [{ "input": 99, "output": 0 }] }]);
            }),
            "samplers[0].input names no accessor",
        ),
        (
            "animation-channel-node-past-the-nodes.gltf",
            with(base.clone(), |v| {
                v["animations"] = json!([{
                    "channels": [{ "sampler": 0, "target": { "node": 7, "path": "translation" } }],
                    "samplers": [{ "input": 0, "output": 0 }] }]);
            }),
            "target.node names no node",
        ),
        (
            "meshopt-huge.gltf",
            with(base.clone(), |v| {
                v["extensionsUsed"] = json!(["EXT_meshopt_compression"]);
                v["extensionsRequired"] = json!(["EXT_meshopt_compression"]);
                // 36 compressed bytes claiming 1.2 GB: refused before anything is allocated.
                v["bufferViews"][0]["extensions"] = json!({ "EXT_meshopt_compression": {
                    "buffer": 0, "byteOffset": 0, "byteLength": 36, "byteStride": 12,
                    "count": 100_000_000u64, "mode": "ATTRIBUTES" } });
            }),
            "cannot come from 36 compressed bytes",
        ),
        (
            "unknown-required.gltf",
            with(base.clone(), |v| {
                v["extensionsUsed"] = json!(["EXT_not_in_tbn"]);
                v["extensionsRequired"] = json!(["EXT_not_in_tbn"]);
            }),
            "does not support",
        ),
        (
            "mode.gltf",
            with(base.clone(), |v| {
                v["meshes"][0]["primitives"][0]["mode"] = 9.into()
            }),
            "invalid glTF",
        ),
        (
            "stride.gltf",
            with(base.clone(), |v| {
                v["bufferViews"][0]["byteStride"] = 4.into()
            }),
            "smaller than an element",
        ),
        (
            "offset.gltf",
            with(base.clone(), |v| {
                v["accessors"][0]["byteOffset"] = 32.into()
            }),
            "run past its bufferView",
        ),
        (
            "offset-overflow.gltf",
            with(base.clone(), |v| {
                v["accessors"][0]["byteOffset"] = (u64::MAX - 4).into()
            }),
            "run past its bufferView",
        ),
        (
            "short-buffer.gltf",
            with(base.clone(), |v| {
                v["buffers"][0]["byteLength"] = 4096.into()
            }),
            "byteLength is 4096",
        ),
        (
            "bad-base64.gltf",
            with(base.clone(), |v| {
                v["buffers"][0]["uri"] = "data:application/octet-stream;base64,@@@@".into()
            }),
            "malformed data: uri",
        ),
        (
            "missing-bin.gltf",
            with(base.clone(), |v| {
                v["buffers"][0]["uri"] = "missing.bin".into()
            }),
            "No such file",
        ),
        (
            "no-uri.gltf",
            with(base.clone(), |v| {
                v["buffers"][0].as_object_mut().unwrap().remove("uri");
            }),
            "no GLB BIN chunk",
        ),
        (
            "uv-ushort.gltf",
            with(base.clone(), |v| {
                v["accessors"][2]["componentType"] = 5123.into();
                v["accessors"][2]["count"] = 3.into();
            }),
            "not allowed here",
        ),
        (
            "sparse.gltf",
            with(
                base.clone(),
                |v| v["accessors"][1]["sparse"] = json!({ "count": 1, "indices": { "bufferView": 0, "componentType": 5125, "byteOffset": 12 }, "values": { "bufferView": 1 } }),
            ),
            "sparse index 1065353216",
        ),
        (
            "nested.gltf",
            format!("{}{}", "[".repeat(200), "]".repeat(200)).into_bytes(),
            "invalid glTF JSON",
        ),
        (
            "not-json.glb",
            glb_with_first_chunk(b"BIN\0"),
            "first chunk is not JSON",
        ),
        ("chunk-past-end.glb", glb_chunk_past_end(), "past the end"),
        (
            "version1.glb",
            {
                let mut g = glb(&base, &[]);
                g[4] = 1;
                g
            },
            "container version 1",
        ),
        (
            "no-position.gltf",
            with(base.clone(), |v| {
                v["meshes"][0]["primitives"][0]["attributes"]
                    .as_object_mut()
                    .unwrap()
                    .remove("POSITION");
            }),
            "POSITION",
        ),
    ]
}

fn glb_with_first_chunk(kind: &[u8; 4]) -> Vec<u8> {
    let mut g = glb(&triangle_gltf(), &[]);
    g[16..20].copy_from_slice(kind);
    g
}

fn glb_chunk_past_end() -> Vec<u8> {
    let mut g = glb(&triangle_gltf(), &[]);
    g[12..16].copy_from_slice(&(1u32 << 30).to_le_bytes());
    g
}

trait PipeIndexRange {
    fn pipe_index_range(self) -> Vec<u8>;
}

impl PipeIndexRange for Vec<u8> {
    /// Rewrites the triangle's index buffer to name vertex 7 of 3.
    fn pipe_index_range(self) -> Vec<u8> {
        let mut value: Value = serde_json::from_slice(&self).unwrap();
        let uri = value["buffers"][0]["uri"].as_str().unwrap().to_string();
        use base64::Engine as _;
        let engine = base64::engine::general_purpose::STANDARD;
        let mut bytes = engine.decode(uri.split_once(',').unwrap().1).unwrap();
        bytes[100..104].copy_from_slice(&7u32.to_le_bytes());
        value["buffers"][0]["uri"] = format!(
            "data:application/octet-stream;base64,{}",
            engine.encode(&bytes)
        )
        .into();
        serde_json::to_vec(&value).unwrap()
    }
}

fn nan_tangent() -> Vec<u8> {
    let mut value = triangle_gltf();
    // Reuse the normals' view as a VEC4 tangent would not fit; add a NaN tangent buffer instead.
    let tangent: [f32; 12] = [
        f32::NAN,
        0.0,
        0.0,
        1.0,
        1.0,
        0.0,
        0.0,
        1.0,
        1.0,
        0.0,
        0.0,
        1.0,
    ];
    use base64::Engine as _;
    let uri = format!(
        "data:application/octet-stream;base64,{}",
        base64::engine::general_purpose::STANDARD.encode(bytemuck::cast_slice(&tangent))
    );
    value["buffers"]
        .as_array_mut()
        .unwrap()
        .push(json!({ "byteLength": 48, "uri": uri }));
    value["bufferViews"]
        .as_array_mut()
        .unwrap()
        .push(json!({ "buffer": 1, "byteLength": 48 }));
    value["accessors"]
        .as_array_mut()
        .unwrap()
        .push(json!({ "bufferView": 4, "componentType": 5126, "count": 3, "type": "VEC4" }));
    value["meshes"][0]["primitives"][0]["attributes"]["TANGENT"] = 4.into();
    serde_json::to_vec(&value).unwrap()
}

#[test]
fn bad_inputs_exit_2_with_one_line_and_leave_nothing_behind() {
    let cases = bad_inputs();
    assert!(cases.len() >= 50, "{} cases", cases.len());
    let mut failures = Vec::new();
    for (name, contents, expected) in &cases {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join(name), contents).unwrap();
        let before = files_in(dir.path());
        let started = std::time::Instant::now();
        let output = tbn_in(dir.path(), &[name, "out.glb", "--backend", "cpu"]);
        let stderr = String::from_utf8_lossy(&output.stderr).into_owned();
        let problems = [
            (output.status.code() != Some(2)).then(|| format!("exit {:?}", output.status.code())),
            (stderr.lines().count() != 1)
                .then(|| format!("{} stderr lines", stderr.lines().count())),
            (!stderr.starts_with("tbn: ")).then(|| "no 'tbn: ' prefix".to_string()),
            (!stderr.contains(expected)).then(|| format!("message lacks '{expected}'")),
            (stderr.contains("panicked") || stderr.contains("internal error"))
                .then(|| "panic".to_string()),
            (files_in(dir.path()) != before)
                .then(|| format!("files left: {:?}", files_in(dir.path()))),
            (std::fs::read(dir.path().join(name)).unwrap() != *contents)
                .then(|| "input changed".to_string()),
            (started.elapsed().as_secs() >= 10).then(|| "took 10 s or more".to_string()),
        ];
        let problems: Vec<String> = problems.into_iter().flatten().collect();
        if !problems.is_empty() {
            failures.push(format!(
                "{name}: {} -- {}",
                problems.join(", "),
                stderr.trim()
            ));
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {} bad inputs mishandled:\n{}",
        failures.len(),
        cases.len(),
        failures.join("\n")
    );
    eprintln!("{} of {} bad inputs handled", cases.len(), cases.len());
}

#[test]
fn malformed_mtl_is_an_error_not_a_panic() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("bad.mtl"), "newmtl a\nKd 1\n").unwrap();
    std::fs::write(
        dir.path().join("m.obj"),
        format!("mtllib bad.mtl\n{CUBE_OBJ}"),
    )
    .unwrap();
    let output = tbn_in(dir.path(), &["m.obj", "out.glb", "--backend", "cpu"]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(2), "{stderr}");
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(stderr.contains("malformed MTL"), "{stderr}");
    assert!(!dir.path().join("out.glb").exists());
}

#[test]
fn output_equal_to_or_linked_to_the_input_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("in.glb");
    std::fs::write(&input, glb(&triangle_gltf(), &[])).unwrap();
    std::os::unix::fs::symlink(&input, dir.path().join("link.glb")).unwrap();
    let original = std::fs::read(&input).unwrap();
    for output in ["in.glb", "link.glb"] {
        let out = tbn_in(dir.path(), &["in.glb", output, "--backend", "cpu"]);
        assert_eq!(out.status.code(), Some(2));
        assert!(String::from_utf8_lossy(&out.stderr).contains("refusing to overwrite the input"));
    }
    let out = tbn_in(dir.path(), &["in.glb", "out.txt", "--backend", "cpu"]);
    assert_eq!(out.status.code(), Some(2));
    assert_eq!(std::fs::read(&input).unwrap(), original);
}

#[test]
fn converts_obj_gltf_and_glb_and_reports_json() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("quad.obj"), CUBE_OBJ).unwrap();
    std::fs::write(
        dir.path().join("tri.gltf"),
        serde_json::to_vec(&triangle_gltf()).unwrap(),
    )
    .unwrap();
    std::fs::write(dir.path().join("tri.glb"), glb(&triangle_gltf(), &[])).unwrap();
    for (input, output) in [
        ("quad.obj", "quad.glb"),
        ("tri.gltf", "tri-out.gltf"),
        ("tri.glb", "tri-out.glb"),
    ] {
        let out = tbn_in(dir.path(), &[input, output, "--backend", "cpu", "--json"]);
        assert!(
            out.status.success(),
            "{input}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let report: Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(report["backend"], "cpu");
        assert_eq!(report["triangles"], if input == "quad.obj" { 2 } else { 1 });
        for stage in ["load", "compute", "write", "total"] {
            assert!(report["timings_ms"][stage].as_f64().is_some(), "{stage}");
        }
        let written = tbn_formats::load(&dir.path().join(output), &Default::default()).unwrap();
        assert_eq!(written.primitives.len(), 1);
    }
    assert!(
        dir.path().join("tri-out.bin").exists(),
        ".gltf output writes its .bin beside it"
    );
    let leftovers: Vec<String> = files_in(dir.path())
        .into_iter()
        .filter(|f| f.ends_with(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}

#[test]
fn no_arguments_runs_the_demo_torus() {
    let dir = tempfile::tempdir().unwrap();
    let out = tbn_in(dir.path(), &["--backend", "cpu"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains("mirrored-torus -> tbn-demo.glb"),
        "{stdout}"
    );
    assert!(stdout.contains("split at mirror seams"), "{stdout}");
    let scene = tbn_formats::load(&dir.path().join("tbn-demo.glb"), &Default::default()).unwrap();
    assert!(scene.primitives[0]
        .attributes
        .iter()
        .any(|a| a.semantic == "NORMAL"));
}

/// The first command a newcomer runs shows the Vulkan path wherever a Vulkan driver is installed
/// (lavapipe here), verified against the CPU; with no driver it says so and runs on the CPU.
#[test]
fn the_demo_runs_on_vulkan_where_a_driver_is_installed_and_says_why_not_elsewhere() {
    let dir = tempfile::tempdir().unwrap();
    if common::gpu().is_some() {
        let out = tbn_in(dir.path(), &[]);
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(stdout.contains(" on gpu ("), "{stdout}");
        assert!(stdout.contains("verified against the CPU"), "{stdout}");
    }
    let out = std::process::Command::new(fixtures::tbn_exe())
        .current_dir(dir.path())
        .env("VK_ICD_FILENAMES", dir.path().join("no-driver.json"))
        .env("VK_DRIVER_FILES", dir.path().join("no-driver.json"))
        .output()
        .unwrap();
    let (stdout, stderr) = (
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr),
    );
    assert!(out.status.success(), "{stderr}");
    assert!(stdout.contains(" on cpu ("), "{stdout}");
    assert!(stderr.contains("the demo ran on the CPU"), "{stderr}");
}

#[test]
fn info_prints_diagnostics_and_writes_nothing() {
    let root = common::corpus();
    let dir = tempfile::tempdir().unwrap();
    let input = root.join("NormalTangentMirrorTest/NormalTangentMirrorTest.glb");
    let out = Command::new(fixtures::tbn_exe())
        .args([
            std::ffi::OsStr::new("info"),
            input.as_os_str(),
            "--json".as_ref(),
        ])
        .current_dir(dir.path())
        .output()
        .unwrap();
    assert!(out.status.success());
    let report: Value = serde_json::from_slice(&out.stdout).unwrap();
    let primitive = &report["primitives"][0];
    assert_eq!(primitive["triangles"], 5240);
    assert_eq!(primitive["mirrored_faces"], 40);
    assert_eq!(primitive["missing_normals"], false);
    assert!(files_in(dir.path()).is_empty());
    let spot = root.join("obj/spot/spot_quadrangulated.obj");
    let out = tbn(&["info".as_ref(), spot.as_os_str()]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("normals missing (computed)"), "{text}");
    let out = tbn(&["info".as_ref(), spot.as_os_str(), "--json".as_ref()]);
    let report: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(
        report["primitives"][0]["uv_seam_positions"]
            .as_u64()
            .unwrap()
            > 0,
        "the cow has UV seams"
    );
}

#[test]
fn gpu_backend_and_verify() {
    let Some(gpu) = common::gpu() else { return };
    drop(gpu);
    let dir = tempfile::tempdir().unwrap();
    let root = common::corpus();
    let input = root.join("NormalTangentTest/NormalTangentTest.glb");
    let out = Command::new(fixtures::tbn_exe())
        .args([
            input.as_os_str(),
            "out.glb".as_ref(),
            "--verify".as_ref(),
            "--json".as_ref(),
        ])
        .current_dir(dir.path())
        .env(
            "TBN_VALIDATION",
            std::env::var("TBN_VALIDATION").unwrap_or_else(|_| "core".into()),
        )
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(report["backend"], "gpu");
    assert!(report["device"].as_str().unwrap().len() > 2);
    assert_eq!(report["verify"]["w_mismatches"], 0);
    assert!(report["verify"]["max_angle_degrees"].as_f64().unwrap() <= 0.001);
    let gpu_timings = &report["timings_ms"]["gpu"];
    for figure in ["upload", "download", "total"] {
        assert!(gpu_timings[figure].as_f64().is_some(), "{figure}");
    }
    // lavapipe has timestamps: every stage of the algorithm that ran, by its name, in order.
    let stages: Vec<&str> = gpu_timings["stages"]
        .as_object()
        .unwrap()
        .iter()
        .map(|(name, ms)| {
            assert!(ms.as_f64().unwrap() >= 0.0, "{name}");
            name.as_str()
        })
        .collect();
    let algorithm = report["algorithm"].as_str().unwrap();
    let algorithm = tbn::Algorithm::from_name(algorithm).unwrap();
    assert_eq!(stages, tbn::gpu::stage_names(algorithm));
    let devices = tbn(&["devices".as_ref()]);
    assert!(devices.status.success());
    assert!(String::from_utf8_lossy(&devices.stdout).contains("maxStorageBufferRange"));
}

#[test]
fn unknown_device_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("quad.obj"), CUBE_OBJ).unwrap();
    let out = tbn_in(
        dir.path(),
        &[
            "quad.obj",
            "out.glb",
            "--backend",
            "gpu",
            "--device",
            "no-such-gpu-name",
        ],
    );
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(stderr.contains("Vulkan"), "{stderr}");
    assert!(!dir.path().join("out.glb").exists());
}

#[test]
fn mtllib_at_a_fifo_is_refused_without_hanging() {
    let dir = tempfile::tempdir().unwrap();
    let fifo = dir.path().join("pipe.mtl");
    assert!(Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .unwrap()
        .success());
    std::fs::write(
        dir.path().join("m.obj"),
        format!("mtllib pipe.mtl\n{CUBE_OBJ}"),
    )
    .unwrap();
    let out = tbn_in(dir.path(), &["m.obj", "out.glb", "--backend", "cpu"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("not a regular file"), "{stderr}");
    assert!(!dir.path().join("out.glb").exists());
}

#[test]
fn size_limits_are_enforced_and_can_be_raised() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("tri.gltf"),
        serde_json::to_vec(&triangle_gltf()).unwrap(),
    )
    .unwrap();
    for (flag, expected) in [
        ("--max-file-bytes", "over the limit of 100"),
        ("--max-json-bytes", "over the limit of 100"),
    ] {
        let out = tbn_in(
            dir.path(),
            &["tri.gltf", "out.glb", "--backend", "cpu", flag, "100"],
        );
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{stderr}");
        assert!(
            stderr.contains(expected) && stderr.contains(flag),
            "{stderr}"
        );
    }
    let out = tbn_in(
        dir.path(),
        &[
            "tri.gltf",
            "out.glb",
            "--backend",
            "cpu",
            "--max-elements",
            "2",
        ],
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--max-elements"));
    let out = tbn_in(
        dir.path(),
        &[
            "tri.gltf",
            "out.glb",
            "--backend",
            "cpu",
            "--max-file-bytes",
            "100000000",
        ],
    );
    assert!(out.status.success());
}

/// Runs tbn under a 2 GiB address-space limit.
fn tbn_bounded(dir: &Path, args: &str) -> Output {
    tbn_bounded_to(dir, 2_097_152, "", args)
}

#[test]
fn a_million_vertex_polygon_and_a_100_mb_line_stay_in_bounded_memory() {
    let dir = tempfile::tempdir().unwrap();
    let n = 1_000_000;
    let mut obj = String::with_capacity(n * 60);
    for i in 0..n {
        let a = i as f64 / n as f64 * std::f64::consts::TAU;
        obj.push_str(&format!(
            "v {} {} 0\nvt {} {}\n",
            a.cos(),
            a.sin(),
            0.5 + 0.5 * a.cos(),
            0.5 + 0.5 * a.sin()
        ));
    }
    obj.push('f');
    for i in 1..=n {
        obj.push_str(&format!(" {i}/{i}"));
    }
    obj.push('\n');
    std::fs::write(dir.path().join("polygon.obj"), obj).unwrap();
    let out = tbn_bounded(dir.path(), "polygon.obj polygon.glb --backend cpu --json");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(report["triangles"], n - 2);

    let mut long = Vec::with_capacity(101 << 20);
    long.extend_from_slice(b"# ");
    long.resize(100 << 20, b'x');
    long.extend_from_slice(format!("\n{CUBE_OBJ}").as_bytes());
    std::fs::write(dir.path().join("long.obj"), long).unwrap();
    let out = tbn_bounded(dir.path(), "long.obj long.glb --backend cpu");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn crlf_non_utf8_names_and_missing_texcoords_are_accepted() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("crlf.obj"), CUBE_OBJ.replace('\n', "\r\n")).unwrap();
    let mut named = b"o caf\xe9\n".to_vec();
    named.extend_from_slice(CUBE_OBJ.as_bytes());
    std::fs::write(dir.path().join("latin1.obj"), named).unwrap();
    std::fs::write(
        dir.path().join("novt.obj"),
        "v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 3\n",
    )
    .unwrap();
    for input in ["crlf.obj", "latin1.obj", "novt.obj"] {
        let out = tbn_in(
            dir.path(),
            &[input, "out.glb", "--backend", "cpu", "--json"],
        );
        assert!(
            out.status.success(),
            "{input}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let report: Value = serde_json::from_slice(&out.stdout).unwrap();
        if input == "novt.obj" {
            // No UVs: no tangents to compute (and no invented TEXCOORD_0), said in a warning.
            assert_eq!(report["fallback_vertices"], 0);
            assert!(
                report["warnings"][0]
                    .as_str()
                    .is_some_and(|w| w.contains("no texture coordinates: left without TANGENT")),
                "{report}"
            );
        }
    }
}

#[test]
fn compare_measures_agreement_with_the_blender_tangents() {
    let dir = tempfile::tempdir().unwrap();
    let reference = common::corpus().join("NormalTangentMirrorTest/NormalTangentMirrorTest.glb");
    let reference = reference.to_str().unwrap();
    for (algorithm, output) in [("mikktspace", "mikk.glb"), ("lengyel", "lengyel.glb")] {
        let out = tbn_in(
            dir.path(),
            &[
                reference,
                output,
                "--algorithm",
                algorithm,
                "--backend",
                "cpu",
                "--overwrite",
                "-q",
            ],
        );
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    // tbn's default matches the TANGENT Blender stored within 0.05 degrees, w on every corner.
    let out = tbn_in(
        dir.path(),
        &[
            "compare",
            "mikk.glb",
            reference,
            "--max-angle",
            "0.05",
            "--json",
        ],
    );
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
    let report: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(report["corners"], 15720);
    assert_eq!(report["w_agreement_percent"], 100.0);
    assert!(
        report["largest_angle_degrees"].as_f64().unwrap() < 0.05,
        "{report}"
    );
    assert_eq!(report["within_0_1_degrees_percent"], 100.0);
    // Lengyel's tangents are not what the baker used: beyond the tolerance, exit 1.
    let out = tbn_in(
        dir.path(),
        &["compare", "lengyel.glb", reference, "--max-angle", "0.05"],
    );
    assert_eq!(out.status.code(), Some(1));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("within 0.1 deg") && text.contains("BEYOND TOLERANCE"),
        "{text}"
    );
    // A file without TANGENT, or other triangles: one line, exit 2.
    generate_torus(dir.path(), "plain.glb", 2000);
    let other = common::corpus().join("NormalTangentTest/NormalTangentTest.glb");
    let other = other.to_str().unwrap();
    let out = tbn_in(dir.path(), &[other, "other.glb", "--backend", "cpu", "-q"]);
    assert!(out.status.success());
    for (a, b, expected) in [
        ("plain.glb", reference, "float VEC4 TANGENT in both"),
        ("other.glb", reference, "not the same triangles"),
    ] {
        let out = tbn_in(dir.path(), &["compare", a, b]);
        assert_eq!(out.status.code(), Some(2), "{a} {b}");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(
            stderr.contains(expected) && stderr.lines().count() == 1,
            "{stderr}"
        );
    }
}

#[test]
fn batch_runs_report_every_file_and_go_on_after_a_bad_one() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("in");
    std::fs::create_dir_all(input.join("nested")).unwrap();
    std::fs::write(input.join("cube.obj"), CUBE_OBJ).unwrap();
    std::fs::write(input.join("broken.gltf"), b"{ not json").unwrap();
    std::fs::write(input.join("empty.obj"), b"# nothing here\n").unwrap();
    std::fs::write(input.join("notes.txt"), b"not a mesh").unwrap();
    let out = tbn_in(
        dir.path(),
        &[
            "generate",
            "sphere",
            "in/nested/sphere.glb",
            "--triangles",
            "5000",
        ],
    );
    assert!(out.status.success());
    let out = tbn_in(dir.path(), &["in", "--out-dir", "out", "--backend", "cpu"]);
    assert_eq!(out.status.code(), Some(2), "one bad file: exit 2");
    let table = String::from_utf8_lossy(&out.stdout);
    assert!(
        table.contains("4 files") && table.contains("2 ok, 2 failed"),
        "{table}"
    );
    assert!(
        table.contains("in/nested/sphere.glb") && table.contains("FAILED"),
        "{table}"
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(stderr.lines().count(), 2, "one line per bad file: {stderr}");
    assert!(
        stderr.contains("broken.gltf") && stderr.contains("empty.obj"),
        "{stderr}"
    );
    // Outputs for the good files only, keeping the folder structure.
    let mut written: Vec<String> = Vec::new();
    for path in [dir.path().join("out"), dir.path().join("out/nested")] {
        written.extend(
            files_in(&path)
                .into_iter()
                .map(|f| format!("{}/{f}", path.file_name().unwrap().to_string_lossy())),
        );
    }
    assert_eq!(written, ["out/cube.glb", "out/nested", "nested/sphere.glb"]);
    // JSON: one entry per file; all good files: exit 0.
    std::fs::remove_file(input.join("broken.gltf")).unwrap();
    std::fs::remove_file(input.join("empty.obj")).unwrap();
    let out = tbn_in(dir.path(), &["in", "--out-dir", "out2", "--json"]);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(report["files"].as_array().unwrap().len(), 2);
    assert_eq!(report["failed"], 0);
    assert!(report["files"]
        .as_array()
        .unwrap()
        .iter()
        .all(|f| f["ok"] == true && f["triangles"].as_u64().unwrap() > 0));
    // Two inputs that would write the same file are refused before anything runs.
    std::fs::write(input.join("cube.gltf"), b"{}").unwrap();
    let out = tbn_in(
        dir.path(),
        &["in/cube.obj", "in/cube.gltf", "--out-dir", "out3"],
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("would both write"));
    assert!(!dir.path().join("out3").exists());
    // Several inputs without --out-dir are a usage error.
    let out = tbn_in(dir.path(), &["in/cube.obj", "in/cube.gltf", "x.glb"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--out-dir"));
}

#[test]
fn preview_writes_a_png_and_refuses_other_names() {
    let dir = tempfile::tempdir().unwrap();
    generate_torus(dir.path(), "t.glb", 3000);
    let out = tbn_in(
        dir.path(),
        &["preview", "t.glb", "-o", "t.png", "--size", "128x96"],
    );
    if !out.status.success() && common::gpu().is_none() {
        return; // no Vulkan device: said by common::gpu()
    }
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let png = std::fs::read(dir.path().join("t.png")).unwrap();
    assert!(png.starts_with(b"\x89PNG"));
    assert_eq!(
        &png[16..24],
        &[0, 0, 0, 128, 0, 0, 0, 96],
        "IHDR width and height"
    );
    let out = tbn_in(dir.path(), &["preview", "t.glb", "-o", "t.jpg"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains(".png"));
    assert!(!dir.path().join("t.jpg").exists());
}

#[test]
fn auto_uses_the_cpu_rather_than_a_software_driver_unless_asked() {
    let Some(gpu) = common::gpu() else { return };
    let software = gpu.info().kind == tbn::gpu::DeviceKind::Cpu;
    drop(gpu);
    let dir = tempfile::tempdir().unwrap();
    // A file, not the demo: the demo shows the Vulkan path wherever a driver is installed.
    generate_torus(dir.path(), "in.glb", 2000);
    let out = tbn_in(dir.path(), &["in.glb", "out.glb", "--json"]);
    assert!(out.status.success());
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let only_software = tbn::gpu::list_devices()
        .unwrap()
        .iter()
        .all(|d| d.kind == tbn::gpu::DeviceKind::Cpu);
    let expected = if only_software { "cpu" } else { "gpu" };
    assert_eq!(report["backend"], expected, "{report}");
    assert_eq!(
        report["warnings"],
        serde_json::json!([]),
        "no warning for the choice"
    );
    if software {
        // Named, the software driver runs.
        let out = tbn_in(dir.path(), &["--json", "--device", "0"]);
        let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(report["backend"], "gpu", "{report}");
    }
}

#[test]
fn no_address_space_limit_aborts_the_process() {
    let dir = tempfile::tempdir().unwrap();
    generate_torus(dir.path(), "t.glb", 200000);
    let (mut refused, mut finished) = (0, 0);
    // The default (auto, which asks the Vulkan loader for devices first) and both CPU algorithms,
    // with this machine's cores and as if it had eight (each thread costs address space).
    for threads in ["", "RAYON_NUM_THREADS=8"] {
        for algorithm in ["", "--backend cpu", "--backend cpu --algorithm lengyel"] {
            for mib in [8, 16, 24, 32, 48, 64, 96, 128, 160, 200, 256, 640] {
                // Below what the executable needs to start (a debug build maps more) the loader,
                // not tbn, fails: such limits are skipped.
                if !tbn_bounded_to(dir.path(), mib * 1024, "", "--version")
                    .status
                    .success()
                {
                    continue;
                }
                let output = dir.path().join("out.glb");
                let _ = std::fs::remove_file(&output);
                let run = tbn_bounded_to(
                    dir.path(),
                    mib * 1024,
                    threads,
                    &format!("t.glb out.glb {algorithm}"),
                );
                let stderr = String::from_utf8_lossy(&run.stderr);
                let case = format!("'{threads} {algorithm}' at {mib} MiB");
                match run.status.code() {
                    Some(0) => {
                        finished += 1;
                        tbn_formats::load(&output, &tbn_formats::Limits::default()).unwrap();
                    }
                    Some(2) => {
                        refused += 1;
                        assert!(
                            stderr.starts_with("tbn: out of memory: ")
                                && stderr.lines().count() == 1,
                            "{case}: {stderr}"
                        );
                        assert!(!output.exists(), "{case} left an output");
                    }
                    code => panic!("{case}: exit {code:?}: {stderr}"),
                }
            }
        }
    }
    assert!(
        refused > 0 && finished > 0,
        "{refused} refused, {finished} finished"
    );
}

#[test]
fn an_address_space_limit_too_small_for_lavapipe_falls_back_to_the_cpu() {
    let dir = tempfile::tempdir().unwrap();
    generate_torus(dir.path(), "t.glb", 20000);
    let lavapipe_only = std::env::var("VK_ICD_FILENAMES").is_ok_and(|v| v.contains("lvp"));
    // 976 MiB: enough for tbn on the CPU, too little for lavapipe to compile its pipelines.
    let auto = tbn_bounded_to(dir.path(), 1_000_000, "", "t.glb auto.glb --device 0");
    assert!(
        auto.status.success(),
        "{}",
        String::from_utf8_lossy(&auto.stderr)
    );
    let gpu = tbn_bounded_to(dir.path(), 1_000_000, "", "t.glb gpu.glb --backend gpu");
    if lavapipe_only {
        let stderr = String::from_utf8_lossy(&auto.stderr);
        assert!(
            stderr.contains("address-space limit") && stderr.contains("used the CPU"),
            "{stderr}"
        );
        assert_eq!(gpu.status.code(), Some(2));
        let stderr = String::from_utf8_lossy(&gpu.stderr);
        assert!(
            stderr.contains("address-space limit") && stderr.lines().count() == 1,
            "{stderr}"
        );
        assert!(!dir.path().join("gpu.glb").exists());
    }
}

/// `compare` reads its files as strictly as the main command: every primitive of the document
/// counts (also one that shares another's accessors), and a tangent glTF refuses (w = 0) agrees
/// with nothing.
#[test]
fn compare_lists_every_primitive_and_counts_invalid_tangents_as_disagreeing() {
    let dir = tempfile::tempdir().unwrap();
    generate_torus(dir.path(), "plain.glb", 200);
    let out = tbn_in(
        dir.path(),
        &["plain.glb", "a.gltf", "--backend", "cpu", "-q"],
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let a: Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("a.gltf")).unwrap()).unwrap();
    // B: the same mesh with a second primitive reading the same accessors.
    let mut b = a.clone();
    let first = b["meshes"][0]["primitives"][0].clone();
    b["meshes"][0]["primitives"]
        .as_array_mut()
        .unwrap()
        .push(first);
    std::fs::write(dir.path().join("b.gltf"), serde_json::to_vec(&b).unwrap()).unwrap();
    let out = tbn_in(dir.path(), &["compare", "a.gltf", "b.gltf"]);
    assert_eq!(
        out.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("has 1 triangle primitives, b.gltf has 2")
    );
    // C: every w set to 0 (its own buffer file, the same JSON otherwise).
    let tangent = a["meshes"][0]["primitives"][0]["attributes"]["TANGENT"]
        .as_u64()
        .unwrap() as usize;
    let view = &a["bufferViews"][a["accessors"][tangent]["bufferView"].as_u64().unwrap() as usize];
    let start = view["byteOffset"].as_u64().unwrap_or(0) as usize
        + a["accessors"][tangent]["byteOffset"].as_u64().unwrap_or(0) as usize;
    let count = a["accessors"][tangent]["count"].as_u64().unwrap() as usize;
    let stride = view["byteStride"].as_u64().unwrap_or(16) as usize;
    let bin = a["buffers"][0]["uri"].as_str().unwrap();
    let mut bytes = std::fs::read(dir.path().join(bin)).unwrap();
    for k in 0..count {
        let w = start + k * stride + 12;
        bytes[w..w + 4].copy_from_slice(&0f32.to_le_bytes());
    }
    std::fs::write(dir.path().join("c.bin"), bytes).unwrap();
    let mut c = a.clone();
    c["buffers"][0]["uri"] = "c.bin".into();
    std::fs::write(dir.path().join("c.gltf"), serde_json::to_vec(&c).unwrap()).unwrap();
    let out = tbn_in(dir.path(), &["compare", "a.gltf", "c.gltf", "--json"]);
    assert_eq!(
        out.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
    let report: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(report["w_agreeing_corners"], 0, "{report}");
    assert_eq!(
        report["invalid_tangents"]["b"], report["corners"],
        "{report}"
    );
}
