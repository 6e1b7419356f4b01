//! Safe writes: the target is the old file or the complete new one, also when tbn is killed
//! mid-write; read-only folders and full disks give one clean error and leave nothing behind.

mod fixtures;

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn tbn() -> Command {
    let mut command = Command::new(fixtures::tbn_exe());
    command.env("RUST_BACKTRACE", "0");
    command
}

fn generate(path: &Path, triangles: u32) {
    let status = tbn()
        .args(["generate", "torus"])
        .arg(path)
        .args(["--triangles", &triangles.to_string()])
        .stdout(Stdio::null())
        .status()
        .unwrap();
    assert!(status.success());
}

#[test]
fn killed_mid_write_leaves_the_old_or_the_new_file() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("big.glb");
    let output = dir.path().join("out.glb");
    generate(&input, 300_000);
    // The "old" target and the complete "new" one, for comparison.
    std::fs::write(&output, b"old contents").unwrap();
    let reference = dir.path().join("reference.glb");
    let started = Instant::now();
    assert!(tbn()
        .arg(&input)
        .arg(&reference)
        .args(["--backend", "cpu", "-q"])
        .status()
        .unwrap()
        .success());
    let full_run = started.elapsed();
    let new = std::fs::read(&reference).unwrap();
    let mut outcomes = [0usize; 2];
    for i in 0..12u32 {
        let mut child = tbn()
            .arg(&input)
            .arg(&output)
            .args(["--backend", "cpu", "-q"])
            .spawn()
            .unwrap();
        std::thread::sleep(
            full_run
                .mul_f64(i as f64 / 10.0)
                .min(Duration::from_secs(20)),
        );
        let _ = child.kill(); // SIGKILL
        let _ = child.wait();
        let now = std::fs::read(&output).unwrap();
        assert!(
            now == b"old contents" || now == new,
            "iteration {i}: the target is partial ({} bytes)",
            now.len()
        );
        outcomes[usize::from(now == new)] += 1;
        std::fs::write(&output, b"old contents").unwrap();
    }
    eprintln!(
        "killed runs: {} left the old file, {} the new one",
        outcomes[0], outcomes[1]
    );
    assert!(outcomes[0] > 0, "some kills should land before the rename");
}

/// A small tmpfs, or `None` (said out loud) where this process may not mount one.
struct Tmpfs(tempfile::TempDir);

impl Tmpfs {
    fn new(size: &str) -> Option<Self> {
        let dir = tempfile::tempdir().unwrap();
        let status = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(dir.path())
            .stderr(Stdio::null())
            .status();
        if status.is_ok_and(|s| s.success()) {
            Some(Tmpfs(dir))
        } else {
            eprintln!("SKIPPED part of this test: cannot mount a tmpfs here (needs root)");
            None
        }
    }

    fn remount_read_only(&self) {
        let status = Command::new("mount")
            .args(["-o", "remount,ro"])
            .arg(self.0.path())
            .status()
            .unwrap();
        assert!(status.success());
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(self.0.path()).status();
    }
}

fn assert_clean_failure(input: &Path, output: &Path, expected: &str) {
    let out = tbn()
        .arg(input)
        .arg(output)
        .args(["--backend", "cpu"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(stderr.contains(expected), "{stderr}");
    let folder = output.parent().unwrap();
    let left: Vec<_> = std::fs::read_dir(folder)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert!(left.is_empty(), "left behind: {left:?}");
}

#[test]
fn full_disk_and_read_only_folder_give_clean_errors() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("torus.glb");
    generate(&input, 20_000);
    if let Some(full) = Tmpfs::new("64k") {
        assert_clean_failure(
            &input,
            &full.0.path().join("out.glb"),
            "No space left on device",
        );
    }
    if let Some(read_only) = Tmpfs::new("1m") {
        read_only.remount_read_only();
        assert_clean_failure(
            &input,
            &read_only.0.path().join("out.glb"),
            "Read-only file system",
        );
    }
    let missing = dir.path().join("no/such/folder/out.glb");
    let out = tbn()
        .arg(&input)
        .arg(&missing)
        .args(["--backend", "cpu"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("No such file or directory"));
}

#[test]
fn new_outputs_get_the_usual_permissions_and_replaced_ones_keep_theirs() {
    use std::os::unix::fs::PermissionsExt;
    let dir = tempfile::tempdir().unwrap();
    let run = || {
        std::process::Command::new("bash")
            .arg("-c")
            .arg(format!(
                "umask 022; exec '{}' -q",
                fixtures::tbn_exe().display()
            ))
            .current_dir(dir.path())
            .status()
            .unwrap()
    };
    assert!(run().success());
    let demo = dir.path().join("tbn-demo.glb");
    let mode = || std::fs::metadata(&demo).unwrap().permissions().mode() & 0o777;
    assert_eq!(
        mode(),
        0o644,
        "0666 less the umask, not the temporary file's 0600"
    );
    std::fs::set_permissions(&demo, std::fs::Permissions::from_mode(0o640)).unwrap();
    assert!(run().success());
    assert_eq!(mode(), 0o640);
}

/// A file-size limit (`ulimit -f`) below the output: SIGXFSZ would end the process with no
/// word and a temporary file left; each writer instead exits 2 with one line and leaves
/// nothing (a batch removes the folder it made).
#[test]
fn a_file_size_limit_is_one_error_and_leaves_nothing() {
    let dir = tempfile::tempdir().unwrap();
    generate(&dir.path().join("big.glb"), 100_000);
    let exe = fixtures::tbn_exe().display().to_string();
    for args in [
        "big.glb out.glb --backend cpu",
        "big.glb out.gltf --backend cpu",
        "big.glb --out-dir o --backend cpu -q",
    ] {
        let out = Command::new("bash")
            .arg("-c")
            .arg(format!("ulimit -f 100; exec '{exe}' {args}"))
            .current_dir(dir.path())
            .env("RUST_BACKTRACE", "0")
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args}: {stderr}");
        assert!(stderr.contains("File too large"), "{args}: {stderr}");
        if !args.contains("--out-dir") {
            assert_eq!(stderr.lines().count(), 1, "{args}: {stderr}");
        }
        let mut left: Vec<String> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        left.sort();
        assert_eq!(left, ["big.glb"], "{args}");
    }
}
