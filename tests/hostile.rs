//! The real `tbn` binary against what an outside attack tried: outputs that are files the input
//! reads, unrelated files beside the output, kills while writing, hostile folders for batches,
//! huge counts, odd but valid files and text meant for the terminal. Every case generates its
//! own files.

mod fixtures;

use fixtures::*;
use serde_json::{json, Value};
use std::path::Path;
use std::process::{Command, Stdio};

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

/// Adds `bytes` to `gltf` as a buffer of its own (a data uri) with one bufferView over it (with
/// `view`'s fields, which may shorten it) and one accessor of it (`accessor`'s fields), used as
/// the first primitive's `semantic`.
fn add_attribute(gltf: &mut Value, semantic: &str, bytes: &[u8], view: Value, accessor: Value) {
    use base64::Engine as _;
    let push = |gltf: &mut Value, key: &str, mut item: Value, extra: Value| {
        for (name, value) in extra.as_object().unwrap() {
            item[name] = value.clone();
        }
        let list = gltf[key].as_array_mut().unwrap();
        list.push(item);
        list.len() - 1
    };
    let uri = format!(
        "data:application/octet-stream;base64,{}",
        base64::engine::general_purpose::STANDARD.encode(bytes)
    );
    let buffer = push(
        gltf,
        "buffers",
        json!({ "byteLength": bytes.len(), "uri": uri }),
        json!({}),
    );
    let view = push(
        gltf,
        "bufferViews",
        json!({ "buffer": buffer, "byteLength": bytes.len() }),
        view,
    );
    let accessor = push(gltf, "accessors", json!({ "bufferView": view }), accessor);
    gltf["meshes"][0]["primitives"][0]["attributes"][semantic] = accessor.into();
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
    assert_valid(&[dir.path().join("b.gltf")]);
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

/// Starts tbn on `args` in `dir`, sends it `signal` after `delay`, waits for it and gives its
/// process id.
fn kill_after(dir: &Path, args: &[&str], signal: &str, delay: std::time::Duration) -> u32 {
    let mut child = Command::new(fixtures::tbn_exe())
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
    child.id()
}

/// The process id in the name of a temporary file tbn left (`.<name>.tbn-<pid>-<n>.tmp`).
fn process_of_temporary(name: &str) -> Option<u32> {
    let file_name = Path::new(name).file_name()?.to_str()?;
    let numbers = file_name.strip_suffix(".tmp")?.rsplit_once(".tbn-")?.1;
    numbers.split_once('-')?.0.parse().ok()
}

/// No handler runs on SIGKILL, so one that lands between a replacement's link and its rename
/// (microseconds) may leave that temporary name, and only that: the next run that writes into
/// the folder removes it. Every other kill leaves nothing.
#[test]
fn kills_at_any_moment_leave_only_whole_pairs_and_no_temporary_file_after_the_next_run() {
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
    // A first whole run, to have an old output and to know when the write starts: half the
    // kills land in the write (the fsync included), the rest anywhere.
    let first = tbn_in(
        dir.path(),
        &["in.glb", "out.gltf", "--backend", "cpu", "--json"],
    );
    assert!(first.status.success());
    let report: Value = serde_json::from_slice(&first.stdout).unwrap();
    let timings = &report["timings_ms"];
    let write_starts =
        (timings["load"].as_f64().unwrap() + timings["compute"].as_f64().unwrap()) as u64;
    let span = timings["total"].as_f64().unwrap() as u64 + 60;
    let mut seed = 0x2545_f491_4f6c_dd1du64;
    let mut random = |below: u64| {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        seed % below.max(1)
    };
    let mut killed = Vec::new();
    for round in 0..40 {
        let signal = ["TERM", "INT", "KILL", "HUP"][round % 4];
        // The process itself takes some 20-40 ms to start and load its libraries.
        let at = if round % 2 == 0 {
            write_starts + 20 + random(span.saturating_sub(write_starts))
        } else {
            random(span)
        };
        let delay = std::time::Duration::from_millis(at);
        let args: &[&str] = match round % 3 {
            0 => &["in.glb", "out.gltf", "--backend", "cpu"],
            1 => &["in.glb", "out.glb", "--backend", "cpu"],
            _ => &["batch", "--out-dir", "batch-out", "--backend", "cpu"],
        };
        let pid = kill_after(dir.path(), args, signal, delay);
        if signal == "KILL" {
            killed.push(pid);
        }
        let left: Vec<String> = temporary_files(dir.path())
            .into_iter()
            .filter(|name| !process_of_temporary(name).is_some_and(|p| killed.contains(&p)))
            .collect();
        assert_eq!(
            left,
            Vec::<String>::new(),
            "after {signal} at {delay:?} of {args:?}"
        );
        let (_, whole) = buffer_of(&dir.path().join("out.gltf"));
        assert!(
            whole,
            "after {signal} at {delay:?}: out.gltf names a partial .bin"
        );
    }
    for args in [
        &["in.glb", "out.gltf", "--backend", "cpu"][..],
        &["in.glb", "out.glb", "--backend", "cpu"],
        &["batch", "--out-dir", "batch-out", "--backend", "cpu"],
    ] {
        assert!(tbn_in(dir.path(), args).status.success());
    }
    assert_eq!(temporary_files(dir.path()), Vec::<String>::new());
}

#[test]
fn a_write_removes_the_temporary_names_of_ended_runs_and_no_other_file() {
    let dir = tempfile::tempdir().unwrap();
    generate_torus(dir.path(), "in.glb", 1_000);
    let mut ended = Command::new("true").spawn().unwrap();
    ended.wait().unwrap();
    let ended = ended.id();
    let left = format!(".out.glb.tbn-{ended}-0.tmp");
    // The test's own process is running: its name stays, as do files that only look alike.
    let running = format!(".out.glb.tbn-{}-0.tmp", std::process::id());
    let others = [".out.glb.tmp", ".out.glb.tbn-x-0.tmp", "notes.tmp"];
    for name in [&left, &running]
        .into_iter()
        .chain(&others.map(String::from))
    {
        std::fs::write(dir.path().join(name), b"old").unwrap();
    }
    assert!(
        tbn_in(dir.path(), &["in.glb", "out.glb", "--backend", "cpu"])
            .status
            .success()
    );
    assert!(!dir.path().join(&left).exists(), "{left} is still there");
    for name in [&running].into_iter().chain(&others.map(String::from)) {
        assert_eq!(
            std::fs::read(dir.path().join(name)).unwrap(),
            b"old",
            "{name}"
        );
    }
}

// No abort, panic, stack overflow or runaway from any input or argument.

/// The triangle glTF with one more accessor of `count` elements of `kind`, no bufferView and one
/// sparse value, used as the attribute `semantic` (or as the indices with `"indices"`).
fn with_zero_filled(semantic: &str, kind: &str, component_type: u32, count: u64) -> Value {
    let mut gltf = triangle_gltf();
    gltf["accessors"].as_array_mut().unwrap().push(json!({
        "componentType": component_type, "count": count, "type": kind,
        // One value over the zeros (what glTF-Transform writes); it also gets the
        // accessor past gltf-json's validation in versions that want a bufferView.
        "sparse": { "count": 1,
                    "indices": { "bufferView": 3, "componentType": 5125 },
                    "values": { "bufferView": 0 } }
    }));
    let primitive = &mut gltf["meshes"][0]["primitives"][0];
    if semantic == "indices" {
        primitive["indices"] = 4.into();
    } else {
        primitive["attributes"][semantic] = 4.into();
    }
    gltf
}

#[test]
fn huge_counts_with_no_buffer_view_are_refused_whatever_the_element_limit() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        (
            "count-2-60.gltf",
            with_zero_filled("_DATA", "VEC4", 5126, (1 << 60) + 1),
        ),
        (
            "count-2-62.gltf",
            with_zero_filled("_DATA", "SCALAR", 5121, 1 << 62),
        ),
        (
            "mat4.gltf",
            with_zero_filled("_MATRIX", "MAT4", 5126, 1 << 28),
        ),
        ("strip.gltf", {
            let mut g = with_zero_filled("indices", "SCALAR", 5125, 1 << 28);
            g["meshes"][0]["primitives"][0]["mode"] = 5.into();
            g
        }),
        ("fan.gltf", {
            let mut g = with_zero_filled("indices", "SCALAR", 5125, 1 << 28);
            g["meshes"][0]["primitives"][0]["mode"] = 6.into();
            g
        }),
        (
            "positions.gltf",
            with_zero_filled("POSITION", "VEC3", 5126, 1 << 27),
        ),
    ];
    for (name, gltf) in &cases {
        write_json(&dir.path().join(name), gltf);
    }
    for (name, _) in &cases {
        for limit in [None, Some("18446744073709551615")] {
            let mut args = vec![*name, "out.glb", "--backend", "cpu"];
            if let Some(limit) = limit {
                args.extend(["--max-elements", limit]);
            }
            let started = std::time::Instant::now();
            let out = tbn_in(dir.path(), &args);
            assert_eq!(
                out.status.code(),
                Some(2),
                "{name} {limit:?}: {}",
                stderr(&out)
            );
            assert_eq!(stderr(&out).lines().count(), 1, "{name}: {}", stderr(&out));
            assert!(stderr(&out).contains(name), "{name}: {}", stderr(&out));
            assert!(
                started.elapsed().as_secs() < 10,
                "{name} took {:?}",
                started.elapsed()
            );
            // Under a 1 GB address-space limit: a cap or out-of-memory line, never an abort.
            let bounded = tbn_bounded_to(dir.path(), 1_000_000, "", &args.join(" "));
            assert_eq!(
                bounded.status.code(),
                Some(2),
                "{name}: {}",
                stderr(&bounded)
            );
            assert_eq!(stderr(&bounded).lines().count(), 1, "{}", stderr(&bounded));
        }
    }
    assert!(!dir.path().join("out.glb").exists());
}

#[test]
fn a_zero_filled_accessor_within_the_files_own_size_loads() {
    // glTF-Transform writes sparse accessors with no bufferView: zeros with a few values.
    let dir = tempfile::tempdir().unwrap();
    write_json(
        &dir.path().join("zeros.gltf"),
        &with_zero_filled("_WEIGHTS", "VEC4", 5126, 3),
    );
    let out = tbn_in(dir.path(), &["zeros.gltf", "out.gltf", "--backend", "cpu"]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert_valid(&[dir.path().join("out.gltf")]);
}

#[test]
fn generate_refuses_more_than_its_documented_cap_at_once() {
    let dir = tempfile::tempdir().unwrap();
    for count in ["1000000000000", "18446744073709551615"] {
        let started = std::time::Instant::now();
        let out = tbn_in(
            dir.path(),
            &["generate", "torus", "t.glb", "--triangles", count],
        );
        assert_refused(&out, "at most 100000000");
        assert!(started.elapsed().as_secs() < 5);
    }
    assert!(files_in(dir.path()).is_empty());
}

#[test]
fn an_error_with_stderr_on_a_full_disk_exits_2_not_an_abort() {
    let dir = tempfile::tempdir().unwrap();
    let full = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/full")
        .unwrap();
    let out = Command::new(fixtures::tbn_exe())
        .args(["missing.obj", "out.glb"])
        .current_dir(dir.path())
        .stderr(full)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn a_batch_of_2000_files_does_not_overflow_a_stack() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("in");
    std::fs::create_dir(&input).unwrap();
    for k in 0..2000 {
        std::fs::write(input.join(format!("m{k:04}.obj")), CUBE_OBJ).unwrap();
    }
    let out = tbn_in(
        dir.path(),
        &["in", "--out-dir", "out", "--backend", "cpu", "-q"],
    );
    assert!(out.status.success(), "{:?}: {}", out.status, stderr(&out));
    assert_eq!(files_in(&dir.path().join("out")).len(), 2000);
}

#[test]
fn a_normal_map_declaring_100000_squared_pixels_is_skipped_not_an_abort() {
    let dir = tempfile::tempdir().unwrap();
    // A PNG header for 100000 x 100000 RGB pixels and a tiny (wrong) image stream.
    let mut png = b"\x89PNG\r\n\x1a\n".to_vec();
    let chunk = |png: &mut Vec<u8>, kind: &[u8], data: &[u8]| {
        png.extend_from_slice(&(data.len() as u32).to_be_bytes());
        let mut crc_input = kind.to_vec();
        crc_input.extend_from_slice(data);
        png.extend_from_slice(&crc_input);
        png.extend_from_slice(&crc32(&crc_input).to_be_bytes());
    };
    let mut header = Vec::new();
    header.extend_from_slice(&100_000u32.to_be_bytes());
    header.extend_from_slice(&100_000u32.to_be_bytes());
    header.extend_from_slice(&[8, 2, 0, 0, 0]);
    chunk(&mut png, b"IHDR", &header);
    chunk(
        &mut png,
        b"IDAT",
        &[0x78, 0x9c, 0x03, 0x00, 0x00, 0x00, 0x00, 0x01],
    );
    chunk(&mut png, b"IEND", &[]);
    std::fs::write(dir.path().join("normal.png"), &png).unwrap();
    let mut gltf = triangle_gltf();
    gltf["images"] = json!([{ "uri": "normal.png" }]);
    gltf["textures"] = json!([{ "source": 0 }]);
    gltf["materials"] = json!([{ "normalTexture": { "index": 0 } }]);
    gltf["meshes"][0]["primitives"][0]["material"] = 0.into();
    write_json(&dir.path().join("mapped.gltf"), &gltf);
    let out = tbn_in(
        dir.path(),
        &["preview", "mapped.gltf", "-o", "p.png", "--size", "64x64"],
    );
    assert_ne!(out.status.code(), Some(134), "{}", stderr(&out));
    assert!(
        out.status.code().is_some(),
        "killed by a signal: {}",
        stderr(&out)
    );
    if out.status.success() {
        assert!(stderr(&out).contains("100000x100000"), "{}", stderr(&out));
    }
}

fn crc32(bytes: &[u8]) -> u32 {
    let mut crc = 0xffff_ffffu32;
    for &b in bytes {
        crc ^= b as u32;
        for _ in 0..8 {
            crc = if crc & 1 != 0 {
                (crc >> 1) ^ 0xedb8_8320
            } else {
                crc >> 1
            };
        }
    }
    !crc
}

#[test]
fn batch_walks_follow_each_folder_once_and_no_link_out_of_the_input() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("in");
    let outside = dir.path().join("elsewhere");
    std::fs::create_dir_all(input.join("a/b")).unwrap();
    std::fs::create_dir(&outside).unwrap();
    std::fs::write(input.join("top.obj"), CUBE_OBJ).unwrap();
    std::fs::write(input.join("a/b/deep.obj"), CUBE_OBJ).unwrap();
    std::fs::write(outside.join("private.obj"), CUBE_OBJ).unwrap();
    let link = |target: &str, at: &str| std::os::unix::fs::symlink(target, input.join(at)).unwrap();
    link(".", "self1");
    link(".", "self2");
    link("..", "a/b/up");
    link("../elsewhere", "out-link");
    let started = std::time::Instant::now();
    let out = tbn_in(
        dir.path(),
        &["in", "--out-dir", "out", "--backend", "cpu", "--json"],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(started.elapsed().as_secs() < 20);
    let report: Value = serde_json::from_slice(&out.stdout).unwrap();
    let mut inputs: Vec<String> = report["files"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f["input"].as_str().unwrap().to_string())
        .collect();
    inputs.sort();
    assert_eq!(inputs, vec!["in/a/b/deep.obj", "in/top.obj"]);
    assert!(
        stderr(&out).contains("did not follow 1 link"),
        "{}",
        stderr(&out)
    );
}

#[test]
fn an_out_dir_inside_the_input_folder_is_not_converted_again() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("in");
    std::fs::create_dir(&input).unwrap();
    std::fs::write(input.join("x.obj"), CUBE_OBJ).unwrap();
    for _ in 0..3 {
        let out = tbn_in(
            dir.path(),
            &["in", "--out-dir", "in/out", "--backend", "cpu", "-q"],
        );
        assert!(out.status.success(), "{}", stderr(&out));
    }
    assert_eq!(walk(&input), vec!["out", "out/x.glb", "x.obj"]);
}

#[test]
fn many_primitives_sharing_one_geometry_are_computed_and_written_once() {
    let dir = tempfile::tempdir().unwrap();
    let mut gltf = triangle_gltf();
    let primitive = gltf["meshes"][0]["primitives"][0].clone();
    gltf["meshes"][0]["primitives"] = Value::Array(vec![primitive; 100_000]);
    write_json(&dir.path().join("copies.gltf"), &gltf);
    let started = std::time::Instant::now();
    let out = tbn_bounded_to(
        dir.path(),
        2_000_000,
        "",
        "copies.gltf out.glb --backend cpu --json",
    );
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(started.elapsed().as_secs() < 30, "{:?}", started.elapsed());
    let written = std::fs::read(dir.path().join("out.glb")).unwrap();
    let json_length = u32::from_le_bytes(written[12..16].try_into().unwrap()) as usize;
    let json: Value = serde_json::from_slice(&written[20..20 + json_length]).unwrap();
    let primitives = json["meshes"][0]["primitives"].as_array().unwrap();
    assert_eq!(primitives.len(), 100_000);
    assert!(primitives.iter().all(|p| p == &primitives[0]));
    assert_eq!(json["accessors"].as_array().unwrap().len(), 5);
    assert_valid(&[dir.path().join("out.glb")]);
}

// What is written is valid or nothing is.

#[test]
fn a_mat3_of_bytes_keeps_its_column_padding() {
    let dir = tempfile::tempdir().unwrap();
    let mut gltf = triangle_gltf();
    // Three MAT3 elements of unsigned bytes: 3 columns of 3 bytes, each padded to 4.
    let matrices: Vec<u8> = (0..36u8)
        .map(|b| if b % 4 == 3 { 0 } else { b + 1 })
        .collect();
    add_attribute(
        &mut gltf,
        "_MATRIX",
        &matrices,
        json!({}),
        json!({ "componentType": 5121, "count": 3, "type": "MAT3" }),
    );
    write_json(&dir.path().join("m.gltf"), &gltf);
    let out = tbn_in(dir.path(), &["m.gltf", "out.gltf", "--backend", "cpu"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let json: Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("out.gltf")).unwrap()).unwrap();
    let bin = std::fs::read(dir.path().join(json["buffers"][0]["uri"].as_str().unwrap())).unwrap();
    let accessor = &json["accessors"][json["meshes"][0]["primitives"][0]["attributes"]["_MATRIX"]
        .as_u64()
        .unwrap() as usize];
    let view = &json["bufferViews"][accessor["bufferView"].as_u64().unwrap() as usize];
    let start = view["byteOffset"].as_u64().unwrap_or(0) as usize;
    let stride = view["byteStride"].as_u64().unwrap_or(12) as usize;
    assert_eq!(stride, 12);
    // The triangle's three vertices stay in order (no split), so the bytes come back as they were.
    let written: Vec<u8> = (0..3)
        .flat_map(|v| bin[start + v * stride..start + v * stride + 12].to_vec())
        .collect();
    assert_eq!(written, matrices);
    assert_valid(&[dir.path().join("out.gltf")]);
}

#[test]
fn an_obj_index_past_32_bits_is_refused_not_wrapped() {
    let dir = tempfile::tempdir().unwrap();
    let obj = "v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\nf 1//1 2//1 3//4294967298\n";
    std::fs::write(dir.path().join("wrap.obj"), obj).unwrap();
    let out = tbn_in(dir.path(), &["wrap.obj", "out.glb", "--backend", "cpu"]);
    assert_refused(&out, "names no normal");
}

#[test]
fn an_integer_position_is_written_with_its_bounds() {
    let dir = tempfile::tempdir().unwrap();
    let mut gltf = triangle_gltf();
    let positions: [u8; 12] = [0, 0, 0, 0, 9, 0, 0, 0, 0, 7, 0, 0];
    let mut bytes = positions.to_vec();
    bytes.extend_from_slice(&[0, 0, 0, 0]);
    add_attribute(
        &mut gltf,
        "POSITION",
        &bytes,
        json!({ "byteLength": 12, "byteStride": 4 }),
        json!({ "componentType": 5121, "count": 3, "type": "VEC3",
                "normalized": true, "min": [0, 0, 0], "max": [9, 7, 0] }),
    );
    write_json(&dir.path().join("u8.gltf"), &gltf);
    let out = tbn_in(dir.path(), &["u8.gltf", "out.gltf", "--backend", "cpu"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let json: Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("out.gltf")).unwrap()).unwrap();
    let position = json["meshes"][0]["primitives"][0]["attributes"]["POSITION"]
        .as_u64()
        .unwrap() as usize;
    assert_eq!(json["accessors"][position]["min"], json!([0, 0, 0]));
    assert_eq!(json["accessors"][position]["max"], json!([9, 7, 0]));
    // Without bounds in the input (it is then invalid) the output still gets them.
    let mut unbounded = gltf.clone();
    unbounded["extensionsUsed"] = json!(["KHR_mesh_quantization"]);
    unbounded["extensionsRequired"] = json!(["KHR_mesh_quantization"]);
    let last = unbounded["accessors"]
        .as_array_mut()
        .unwrap()
        .last_mut()
        .unwrap();
    last.as_object_mut().unwrap().remove("normalized");
    last.as_object_mut().unwrap().remove("min");
    last.as_object_mut().unwrap().remove("max");
    write_json(&dir.path().join("u8.gltf"), &unbounded);
    let out = tbn_in(dir.path(), &["u8.gltf", "out.gltf", "--backend", "cpu"]);
    if out.status.success() {
        let json: Value =
            serde_json::from_slice(&std::fs::read(dir.path().join("out.gltf")).unwrap()).unwrap();
        assert_eq!(json["accessors"][position]["max"], json!([9, 7, 0]));
        assert_valid(&[dir.path().join("out.gltf")]);
    } else {
        assert_refused(&out, "POSITION");
    }
}

#[test]
fn non_finite_colours_are_refused_and_out_of_range_ones_clamped_with_a_warning() {
    let dir = tempfile::tempdir().unwrap();
    let faces = "vt 0 0\nvt 1 0\nvt 0 1\nf 1/1 2/2 3/3\n";
    std::fs::write(dir.path().join("nan.mtl"), "newmtl m\nKd nan 0.5 0.5\n").unwrap();
    std::fs::write(dir.path().join("big.mtl"), "newmtl m\nKd 1e39 0.5 0.5\n").unwrap();
    std::fs::write(dir.path().join("hdr.mtl"), "newmtl m\nKd 2 0.5 0.5\n").unwrap();
    let positions = "v 0 0 0\nv 1 0 0\nv 0 1 0\n";
    for (name, mtl) in [("nan", "nan.mtl"), ("big", "big.mtl")] {
        let obj = format!("mtllib {mtl}\nusemtl m\n{positions}{faces}");
        std::fs::write(dir.path().join(format!("{name}.obj")), obj).unwrap();
        let out = tbn_in(
            dir.path(),
            &[&format!("{name}.obj"), "out.glb", "--backend", "cpu"],
        );
        assert_refused(&out, "is not a finite colour");
    }
    let obj = format!("mtllib hdr.mtl\nusemtl m\n{positions}{faces}");
    std::fs::write(dir.path().join("hdr.obj"), obj).unwrap();
    let out = tbn_in(
        dir.path(),
        &["hdr.obj", "out.glb", "--backend", "cpu", "-q"],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(
        stderr(&out).contains("clamped"),
        "warnings are not hidden by -q"
    );
    assert_valid(&[dir.path().join("out.glb")]);
    let colours = "v 0 0 0 nan 0 0\nv 1 0 0 1 1 1\nv 0 1 0 1 1 1\n";
    std::fs::write(dir.path().join("colour.obj"), format!("{colours}{faces}")).unwrap();
    let out = tbn_in(dir.path(), &["colour.obj", "out.glb", "--backend", "cpu"]);
    assert_refused(&out, "COLOR_0 of vertex 0 is not finite");
}

#[test]
fn obj_lines_and_points_pass_through_as_line_and_point_primitives() {
    let dir = tempfile::tempdir().unwrap();
    let obj = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 2 2 2\nvt 0 0\nvt 1 0\nvt 0 1\n\
               f 1/1 2/2 3/3\nl 1 2 3 4\np 4\n";
    std::fs::write(dir.path().join("lines.obj"), obj).unwrap();
    let out = tbn_in(
        dir.path(),
        &["lines.obj", "out.gltf", "--backend", "cpu", "--json"],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let report: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(report["triangles"], 1, "the polyline is not a triangle");
    let json: Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("out.gltf")).unwrap()).unwrap();
    let modes: Vec<u64> = json["meshes"]
        .as_array()
        .unwrap()
        .iter()
        .flat_map(|m| m["primitives"].as_array().unwrap().iter())
        .map(|p| p["mode"].as_u64().unwrap_or(4))
        .collect();
    assert_eq!(modes, vec![4, 1, 0]);
    let lines = &json["meshes"][1]["primitives"][0];
    let indices = &json["accessors"][lines["indices"].as_u64().unwrap() as usize];
    assert_eq!(indices["count"], 6, "l 1 2 3 4 is three segments");
    assert_valid(&[dir.path().join("out.gltf")]);
}

#[test]
fn required_extensions_tbn_does_not_know_are_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let mut gltf = triangle_gltf();
    gltf["extensionsUsed"] = json!(["EXT_made_up"]);
    gltf["extensionsRequired"] = json!(["EXT_made_up"]);
    write_json(&dir.path().join("x.gltf"), &gltf);
    let out = tbn_in(dir.path(), &["x.gltf", "out.glb", "--backend", "cpu"]);
    assert_refused(
        &out,
        "extensionsRequired names EXT_made_up, which tbn does not support",
    );
}

#[test]
fn a_draco_primitive_is_refused_even_when_the_extension_is_only_used() {
    let dir = tempfile::tempdir().unwrap();
    let mut gltf = triangle_gltf();
    gltf["extensionsUsed"] = json!(["KHR_draco_mesh_compression"]);
    gltf["meshes"][0]["primitives"][0]["extensions"] = json!({ "KHR_draco_mesh_compression": { "bufferView": 0, "attributes": { "POSITION": 0 } } });
    write_json(&dir.path().join("d.gltf"), &gltf);
    let out = tbn_in(dir.path(), &["d.gltf", "out.glb", "--backend", "cpu"]);
    assert_refused(&out, "compressed with KHR_draco_mesh_compression");
}

#[test]
fn a_glb_with_a_second_json_chunk_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let mut file = glb(&triangle_gltf(), &[]);
    let second = b"{}  ";
    file.extend_from_slice(&(second.len() as u32).to_le_bytes());
    file.extend_from_slice(b"JSON");
    file.extend_from_slice(second);
    let total = file.len() as u32;
    file[8..12].copy_from_slice(&total.to_le_bytes());
    std::fs::write(dir.path().join("two.glb"), &file).unwrap();
    let out = tbn_in(dir.path(), &["two.glb", "out.glb", "--backend", "cpu"]);
    assert_refused(&out, "a second JSON chunk");
}

#[test]
fn an_output_name_that_is_not_utf8_is_refused() {
    use std::os::unix::ffi::OsStrExt;
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("in.glb"), glb(&triangle_gltf(), &[])).unwrap();
    let name = std::ffi::OsStr::from_bytes(b"out\xff.gltf");
    let out = Command::new(fixtures::tbn_exe())
        .arg("in.glb")
        .arg(name)
        .args(["--backend", "cpu"])
        .current_dir(dir.path())
        .output()
        .unwrap();
    assert_refused(&out, "valid UTF-8");
    assert_eq!(files_in(dir.path()), vec!["in.glb"]);
}

// Messages are safe and useful.

#[test]
fn names_from_files_reach_the_terminal_escaped_and_short() {
    let dir = tempfile::tempdir().unwrap();
    let mut gltf = triangle_gltf();
    gltf["meshes"][0]["name"] =
        format!("\u{1b}[2J\u{1b}]0;owned\u{7}{}", "x".repeat(10 << 20)).into();
    // An index past the vertices, so the name reaches an error message.
    let mut bad = gltf.clone();
    bad["accessors"][3]["componentType"] = 5121.into();
    bad["bufferViews"][3]["byteLength"] = 3.into();
    bad["accessors"][3]["count"] = 3.into();
    use base64::Engine as _;
    let mut bytes = base64::engine::general_purpose::STANDARD
        .decode(
            bad["buffers"][0]["uri"]
                .as_str()
                .unwrap()
                .split_once(',')
                .unwrap()
                .1,
        )
        .unwrap();
    bytes[96..99].copy_from_slice(&[0, 1, 77]);
    bad["buffers"][0]["uri"] = format!(
        "data:application/octet-stream;base64,{}",
        base64::engine::general_purpose::STANDARD.encode(&bytes)
    )
    .into();
    write_json(&dir.path().join("evil.gltf"), &bad);
    let out = tbn_in(dir.path(), &["evil.gltf", "out.glb", "--backend", "cpu"]);
    let text = stderr(&out);
    assert_refused(&out, "evil.gltf: mesh 0 '\\u{1b}[2J");
    assert!(!text.contains('\u{1b}') && !text.contains('\u{7}'));
    assert!(text.len() < 1000, "{} bytes", text.len());
    assert!(text.contains("index 2 is 77"), "{text}");
}

#[test]
fn two_bad_files_in_a_batch_give_two_lines_that_name_them() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("in");
    std::fs::create_dir(&input).unwrap();
    let bad = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n";
    std::fs::write(input.join("a.obj"), bad).unwrap();
    std::fs::write(input.join("b.obj"), bad).unwrap();
    let out = tbn_in(
        dir.path(),
        &["in", "--out-dir", "out", "--backend", "cpu", "-q"],
    );
    assert_eq!(out.status.code(), Some(2));
    let text = stderr(&out);
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 2, "{text}");
    assert!(lines.iter().any(|l| l.contains("in/a.obj")), "{text}");
    assert!(lines.iter().any(|l| l.contains("in/b.obj")), "{text}");
    assert!(
        !dir.path().join("out").exists(),
        "an output folder with nothing in it"
    );
}

#[test]
fn a_closed_or_full_stdout_never_hides_a_failure() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("in");
    std::fs::create_dir(&input).unwrap();
    std::fs::write(input.join("good.obj"), CUBE_OBJ).unwrap();
    std::fs::write(input.join("bad.obj"), "v 0 0 0\nf 1 2 3\n").unwrap();
    let tbn = fixtures::tbn_exe();
    let closed = Command::new("bash")
        .arg("-c")
        .arg(format!(
            "'{}' in --out-dir out --backend cpu | true; echo ${{PIPESTATUS[0]}}",
            tbn.display()
        ))
        .current_dir(dir.path())
        .output()
        .unwrap();
    assert_eq!(String::from_utf8_lossy(&closed.stdout).trim(), "2");
    assert!(stderr(&closed).contains("bad.obj"), "{}", stderr(&closed));
    let full = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/full")
        .unwrap();
    let out = Command::new(tbn)
        .args(["in/good.obj", "good.glb", "--backend", "cpu"])
        .current_dir(dir.path())
        .stdout(full)
        .output()
        .unwrap();
    assert_refused(&out, "standard output: No space left on device");
}

#[test]
fn odd_but_common_files_are_read() {
    let dir = tempfile::tempdir().unwrap();
    let cr_only = "v 0 0 0\rv 1 0 0\rv 0 1 0\rvt 0 0\rvt 1 0\rvt 0 1\rf 1/1 2/2 3/3\r";
    std::fs::write(dir.path().join("mac.obj"), cr_only).unwrap();
    let body = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";
    std::fs::write(
        dir.path().join("empty-mtllib.obj"),
        format!("mtllib\n{body}"),
    )
    .unwrap();
    std::fs::write(dir.path().join("m.mtl"), "newmtl m\nKd 1 0 0\n").unwrap();
    std::fs::write(
        dir.path().join("tab-mtllib.obj"),
        format!("mtllib\tm.mtl\nusemtl m\n{body}"),
    )
    .unwrap();
    let mut text = b"\xEF\xBB\xBF".to_vec();
    text.extend_from_slice(&serde_json::to_vec(&triangle_gltf()).unwrap());
    std::fs::write(dir.path().join("bom.gltf"), &text).unwrap();
    let mut padded = glb(&triangle_gltf(), &[]);
    // NULs instead of spaces after the GLB's JSON (the chunk stays 4-byte aligned).
    let json_length = u32::from_le_bytes(padded[12..16].try_into().unwrap()) as usize;
    padded.splice(20 + json_length..20 + json_length, [0u8; 4]);
    let total = padded.len() as u32;
    padded[8..12].copy_from_slice(&total.to_le_bytes());
    padded[12..16].copy_from_slice(&((json_length + 4) as u32).to_le_bytes());
    std::fs::write(dir.path().join("nul.glb"), &padded).unwrap();
    for name in [
        "mac.obj",
        "empty-mtllib.obj",
        "tab-mtllib.obj",
        "bom.gltf",
        "nul.glb",
    ] {
        let out = tbn_in(dir.path(), &[name, "out.glb", "--backend", "cpu", "--json"]);
        assert!(out.status.success(), "{name}: {}", stderr(&out));
        let report: Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(report["triangles"], 1, "{name}");
    }
}

/// `TBN_BATCH_FILES` tiny files (100,000 unless set) in nested folders with link loops, and
/// one bad file: each good file converted once, the bad one named, exit 2. Ignored by default
/// (minutes); `scripts/test` runs it on the release build.
#[test]
#[ignore]
fn a_batch_of_100000_tiny_files_with_link_loops_converts_each_once() {
    let count: usize = std::env::var("TBN_BATCH_FILES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(100_000);
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("in");
    for outer in 0..100 {
        for inner in 0..10 {
            let folder = input.join(format!("{outer}/{inner}"));
            std::fs::create_dir_all(&folder).unwrap();
            if inner == 0 {
                // A loop back to the top, and one to this folder itself.
                std::os::unix::fs::symlink("../..", folder.join("top")).unwrap();
                std::os::unix::fs::symlink(".", folder.join("here")).unwrap();
            }
        }
    }
    for k in 0..count {
        let folder = input.join(format!("{}/{}", k % 100, (k / 100) % 10));
        std::fs::write(folder.join(format!("m{k}.obj")), CUBE_OBJ).unwrap();
    }
    std::fs::write(input.join("0/0/bad.obj"), "v 0 0 0\nf 1 2 3\n").unwrap();
    let started = std::time::Instant::now();
    let out = Command::new(fixtures::tbn_exe())
        .args(["in", "--out-dir", "out", "--backend", "cpu", "--json"])
        .current_dir(dir.path())
        .output()
        .unwrap();
    let text = stderr(&out);
    assert_eq!(out.status.code(), Some(2), "{text}");
    assert_eq!(text.lines().count(), 1, "{text}");
    assert!(text.contains("in/0/0/bad.obj"), "{text}");
    let report: Value = serde_json::from_slice(&out.stdout).unwrap();
    let files = report["files"].as_array().unwrap();
    assert_eq!(files.len(), count + 1);
    let mut inputs: Vec<&str> = files.iter().map(|f| f["input"].as_str().unwrap()).collect();
    inputs.sort_unstable();
    inputs.dedup();
    assert_eq!(inputs.len(), count + 1, "a file converted twice");
    assert_eq!(report["failed"], 1);
    eprintln!("{count} files in {:.1} s", started.elapsed().as_secs_f64());
}

#[test]
fn an_image_named_a_thousand_times_is_embedded_once() {
    let dir = tempfile::tempdir().unwrap();
    let mut png = b"\x89PNG\r\n\x1a\n".to_vec();
    png.resize(1 << 20, 7);
    std::fs::write(dir.path().join("big.png"), &png).unwrap();
    let mut gltf = triangle_gltf();
    gltf["images"] = Value::Array(vec![json!({ "uri": "big.png" }); 1000]);
    write_json(&dir.path().join("many.gltf"), &gltf);
    let out = tbn_bounded_to(dir.path(), 1_000_000, "", "many.gltf out.glb --backend cpu");
    assert!(out.status.success(), "{}", stderr(&out));
    let size = std::fs::metadata(dir.path().join("out.glb")).unwrap().len();
    assert!(size < 2 << 20, "{size} bytes");
}
