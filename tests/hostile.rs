//! The real `tbn` binary against what an outside attack tried: outputs that are files the input
//! reads, unrelated files beside the output, kills while writing, hostile folders for batches,
//! huge counts, odd but valid files and text meant for the terminal. Every case generates its
//! own files.

mod fixtures;

use fixtures::*;
use serde_json::{json, Value};
use std::path::Path;
use std::process::{Command, Output, Stdio};

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn assert_refused(out: &Output, words: &str) {
    let text = stderr(out);
    assert_eq!(out.status.code(), Some(2), "{text}");
    assert!(text.contains(words), "expected '{words}' in: {text}");
    assert_eq!(text.lines().count(), 1, "one line: {text}");
}

/// The triangle glTF with its buffer in the file `name` beside it instead of a data uri.
fn triangle_gltf_with_buffer(dir: &Path, name: &str) -> Value {
    let mut gltf = triangle_gltf();
    let uri = gltf["buffers"][0]["uri"].as_str().unwrap().to_string();
    use base64::Engine as _;
    let bytes = base64::engine::general_purpose::STANDARD
        .decode(uri.split_once(',').unwrap().1)
        .unwrap();
    std::fs::write(dir.join(name), bytes).unwrap();
    gltf["buffers"][0]["uri"] = name.into();
    gltf
}

fn write_json(path: &Path, value: &Value) {
    std::fs::write(path, serde_json::to_vec(value).unwrap()).unwrap();
}

/// The buffer file a `.gltf` names, and whether it holds `byteLength` bytes.
fn buffer_of(gltf: &Path) -> (String, bool) {
    let json: Value = serde_json::from_slice(&std::fs::read(gltf).unwrap()).unwrap();
    let name = json["buffers"][0]["uri"].as_str().unwrap().to_string();
    let length = json["buffers"][0]["byteLength"].as_u64().unwrap();
    let path = gltf.parent().unwrap().join(&name);
    let whole = std::fs::metadata(path).is_ok_and(|m| m.len() == length);
    (name, whole)
}

fn temporary_files(dir: &Path) -> Vec<String> {
    walk(dir)
        .into_iter()
        .filter(|name| name.contains(".tbn-") || name.ends_with(".tmp"))
        .collect()
}

/// Every path under `dir` (links not followed), relative.
fn walk(dir: &Path) -> Vec<String> {
    let mut found = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(folder) = stack.pop() {
        for entry in std::fs::read_dir(&folder).unwrap().flatten() {
            let path = entry.path();
            if entry.file_type().unwrap().is_dir() {
                stack.push(path.clone());
            }
            found.push(path.strip_prefix(dir).unwrap().display().to_string());
        }
    }
    found.sort();
    found
}

// Nothing the input reads is ever written.

#[test]
fn a_glb_output_that_is_the_inputs_external_buffer_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    write_json(
        &dir.path().join("a.gltf"),
        &triangle_gltf_with_buffer(dir.path(), "b.glb"),
    );
    let before = std::fs::read(dir.path().join("b.glb")).unwrap();
    let out = tbn_in(dir.path(), &["a.gltf", "b.glb", "--backend", "cpu"]);
    assert_refused(&out, "refusing to overwrite the input");
    assert_eq!(std::fs::read(dir.path().join("b.glb")).unwrap(), before);
}

#[test]
fn a_gltf_output_never_writes_over_the_bin_its_input_reads() {
    let dir = tempfile::tempdir().unwrap();
    write_json(
        &dir.path().join("a.gltf"),
        &triangle_gltf_with_buffer(dir.path(), "b.bin"),
    );
    let before = std::fs::read(dir.path().join("b.bin")).unwrap();
    let out = tbn_in(dir.path(), &["a.gltf", "b.gltf", "--backend", "cpu"]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(std::fs::read(dir.path().join("b.bin")).unwrap(), before);
    let (name, whole) = buffer_of(&dir.path().join("b.gltf"));
    assert_eq!(name, "b-1.bin");
    assert!(whole);
    let reload = tbn_in(dir.path(), &["info", "b.gltf"]);
    assert!(reload.status.success(), "{}", stderr(&reload));
}

#[test]
fn a_hard_link_to_the_inputs_buffer_is_refused_as_output() {
    let dir = tempfile::tempdir().unwrap();
    write_json(
        &dir.path().join("a.gltf"),
        &triangle_gltf_with_buffer(dir.path(), "data.bin"),
    );
    std::fs::hard_link(dir.path().join("data.bin"), dir.path().join("other.glb")).unwrap();
    let before = std::fs::read(dir.path().join("data.bin")).unwrap();
    let out = tbn_in(
        dir.path(),
        &["a.gltf", "./sub/../other.glb", "--backend", "cpu"],
    );
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    std::fs::create_dir(dir.path().join("sub")).unwrap();
    let out = tbn_in(
        dir.path(),
        &["a.gltf", "./sub/../other.glb", "--backend", "cpu"],
    );
    assert_refused(&out, "refusing to overwrite the input");
    assert_eq!(std::fs::read(dir.path().join("data.bin")).unwrap(), before);
}

#[test]
fn an_unrelated_bin_beside_a_gltf_output_is_left_alone_and_named() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("in.glb"), glb(&triangle_gltf(), &[])).unwrap();
    std::fs::write(dir.path().join("out.bin"), b"somebody's data").unwrap();
    let out = tbn_in(dir.path(), &["in.glb", "out.gltf", "--backend", "cpu"]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(
        std::fs::read(dir.path().join("out.bin")).unwrap(),
        b"somebody's data"
    );
    assert!(stderr(&out).contains("out.bin exists and is not this output's buffer"));
    let (name, whole) = buffer_of(&dir.path().join("out.gltf"));
    assert_eq!(name, "out-1.bin");
    assert!(whole);
}

#[test]
fn writing_a_gltf_output_again_replaces_its_pair_and_leaves_no_stale_bin() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("in.glb"), glb(&triangle_gltf(), &[])).unwrap();
    for _ in 0..3 {
        let out = tbn_in(dir.path(), &["in.glb", "out.gltf", "--backend", "cpu"]);
        assert!(out.status.success(), "{}", stderr(&out));
        assert!(!stderr(&out).contains("warning"), "{}", stderr(&out));
        let (name, whole) = buffer_of(&dir.path().join("out.gltf"));
        assert!(whole);
        let bins: Vec<String> = files_in(dir.path())
            .into_iter()
            .filter(|n| n.ends_with(".bin"))
            .collect();
        assert_eq!(bins, vec![name]);
    }
}

#[test]
fn a_gltf_output_that_is_a_folder_fails_before_anything_is_written() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("in.glb"), glb(&triangle_gltf(), &[])).unwrap();
    std::fs::create_dir(dir.path().join("out.gltf")).unwrap();
    let out = tbn_in(dir.path(), &["in.glb", "out.gltf", "--backend", "cpu"]);
    assert_refused(&out, "not a regular file");
    assert_eq!(files_in(dir.path()), vec!["in.glb", "out.gltf"]);
}

#[test]
fn preview_never_overwrites_its_own_input_whatever_its_name() {
    let dir = tempfile::tempdir().unwrap();
    let input = glb(&triangle_gltf(), &[]);
    std::fs::write(dir.path().join("x.png"), &input).unwrap();
    let out = tbn_in(dir.path(), &["preview", "x.png", "-o", "x.png"]);
    assert_refused(&out, "refusing to overwrite the input");
    assert_eq!(std::fs::read(dir.path().join("x.png")).unwrap(), input);
}

#[test]
fn a_batch_output_that_is_another_inputs_file_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("in");
    std::fs::create_dir(&input).unwrap();
    std::fs::write(input.join("a.obj"), CUBE_OBJ).unwrap();
    // `a.obj` becomes `in/a.glb`, which is itself an input of the batch.
    std::fs::write(input.join("a.glb"), glb(&triangle_gltf(), &[])).unwrap();
    let before = std::fs::read(input.join("a.glb")).unwrap();
    let out = tbn_in(
        dir.path(),
        &[
            "in/a.obj",
            "in/a.glb",
            "--out-dir",
            "in",
            "--backend",
            "cpu",
        ],
    );
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(stderr(&out).contains("would both write") || stderr(&out).contains("refusing"));
    assert_eq!(std::fs::read(input.join("a.glb")).unwrap(), before);
}

#[test]
fn inputs_and_buffers_that_are_fifos_are_refused_without_blocking() {
    let dir = tempfile::tempdir().unwrap();
    let fifo = |name: &str| {
        let status = Command::new("mkfifo")
            .arg(dir.path().join(name))
            .status()
            .unwrap();
        assert!(status.success());
    };
    fifo("pipe.glb");
    fifo("pipe.bin");
    let mut gltf = triangle_gltf();
    gltf["buffers"][0]["uri"] = "pipe.bin".into();
    write_json(&dir.path().join("a.gltf"), &gltf);
    for input in ["pipe.glb", "a.gltf"] {
        let started = std::time::Instant::now();
        let out = tbn_in(dir.path(), &[input, "out.glb", "--backend", "cpu"]);
        assert_refused(&out, "not a regular file");
        assert!(started.elapsed().as_secs() < 10);
    }
    assert!(!dir.path().join("out.glb").exists());
}

// No temporary file survives a signal, and a `.gltf` never names a `.bin` that is not whole.

/// Starts tbn on `args` in `dir` and sends `signal` after `delay`; returns whether it was
/// still running then.
fn kill_after(dir: &Path, args: &[&str], signal: &str, delay: std::time::Duration) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_tbn"))
        .args(args)
        .current_dir(dir)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(delay);
    let _ = Command::new("kill")
        .args([&format!("-{signal}"), &child.id().to_string()])
        .status();
    let _ = child.wait();
}

#[test]
fn kills_at_any_moment_leave_no_temporary_file_and_only_whole_pairs() {
    let dir = tempfile::tempdir().unwrap();
    generate_torus(dir.path(), "in.glb", 200_000);
    let batch_in = dir.path().join("batch");
    std::fs::create_dir(&batch_in).unwrap();
    for k in 0..4 {
        std::fs::copy(
            dir.path().join("in.glb"),
            batch_in.join(format!("m{k}.glb")),
        )
        .unwrap();
    }
    // A first whole run of each, to measure how long one takes and to have old outputs.
    let started = std::time::Instant::now();
    assert!(
        tbn_in(dir.path(), &["in.glb", "out.gltf", "--backend", "cpu"])
            .status
            .success()
    );
    let span = started.elapsed().as_millis() as u64 + 50;
    let mut seed = 0x2545_f491_4f6c_dd1du64;
    let mut random = |below: u64| {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        seed % below.max(1)
    };
    for round in 0..24 {
        let signal = ["TERM", "INT", "KILL", "HUP"][round % 4];
        let delay = std::time::Duration::from_millis(random(span));
        let args: &[&str] = match round % 3 {
            0 => &["in.glb", "out.gltf", "--backend", "cpu"],
            1 => &["in.glb", "out.glb", "--backend", "cpu"],
            _ => &["batch", "--out-dir", "batch-out", "--backend", "cpu"],
        };
        kill_after(dir.path(), args, signal, delay);
        assert_eq!(
            temporary_files(dir.path()),
            Vec::<String>::new(),
            "after {signal} at {delay:?} of {args:?}"
        );
        let (_, whole) = buffer_of(&dir.path().join("out.gltf"));
        assert!(
            whole,
            "after {signal} at {delay:?}: out.gltf names a partial .bin"
        );
    }
}
