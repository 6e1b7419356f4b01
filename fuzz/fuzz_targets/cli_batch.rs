//! Any bytes as a folder tree (folders, mesh files, links anywhere, loops included) and a batch
//! command line over it, run through the real binary: it ends within 20 seconds with exit 0, 1
//! or 2 (never a signal), leaves no temporary file, and writes nothing outside its output folder.
//! Needs `target/release/tbn` (scripts/fuzz builds it).
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::{Path, PathBuf};
use std::process::Command;

const OBJ: &str = "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nf 1/1 2/2 3/3\n";
const FLAGS: &[&str] = &["--algorithm", "lengyel", "--json", "-q", "--verify", "--max-elements", "2", "--out-dir"];

fn every_path(root: &Path) -> Vec<PathBuf> {
    let mut found = Vec::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(folder) = stack.pop() {
        for entry in std::fs::read_dir(&folder).into_iter().flatten().flatten() {
            if entry.file_type().is_ok_and(|t| t.is_dir()) {
                stack.push(entry.path());
            }
            found.push(entry.path());
        }
    }
    found
}

fuzz_target!(|data: &[u8]| {
    let dir = tempfile::tempdir().expect("a temporary folder");
    let input = dir.path().join("in");
    std::fs::create_dir(&input).unwrap();
    let mut folders = vec![input.clone()];
    let mut bytes = data.iter().copied();
    let mut arguments: Vec<String> = vec!["in".into()];
    let mut out_dir = "out".to_string();
    while let (Some(op), Some(arg)) = (bytes.next(), bytes.next()) {
        let folder = folders[arg as usize % folders.len()].clone();
        let name = format!("n{}", op >> 3);
        match op & 7 {
            0 => {
                let _ = std::fs::create_dir(folder.join(&name));
                folders.push(folder.join(&name));
            }
            1 => drop(std::fs::write(folder.join(format!("{name}.obj")), OBJ)),
            2 => drop(std::fs::write(folder.join(format!("{name}.gltf")), &data[..data.len().min(64)])),
            // Links to a folder above, to itself, to outside the input, dangling.
            3 => drop(std::os::unix::fs::symlink("..", folder.join(&name))),
            4 => drop(std::os::unix::fs::symlink(".", folder.join(&name))),
            5 => drop(std::os::unix::fs::symlink(dir.path(), folder.join(&name))),
            6 => arguments.push(FLAGS[arg as usize % FLAGS.len()].to_string()),
            _ => out_dir = format!("in/{name}"),
        }
    }
    let mut command = Command::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../target/release/tbn"));
    command.args(&arguments).args(["--out-dir", &out_dir, "--backend", "cpu"]).current_dir(dir.path());
    let before: Vec<PathBuf> = every_path(dir.path());
    let mut child = command
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("target/release/tbn runs");
    let started = std::time::Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        assert!(started.elapsed().as_secs() < 20, "the batch ran for 20 s: {arguments:?}");
        std::thread::sleep(std::time::Duration::from_millis(2));
    };
    assert!(matches!(status.code(), Some(0..=2)), "{status:?} for {arguments:?}");
    // The output folder may itself be a link (to the input folder, say): compare real paths.
    let out = dir.path().join(&out_dir).canonicalize().unwrap_or_else(|_| dir.path().join(&out_dir));
    for path in every_path(dir.path()) {
        let name = path.file_name().unwrap_or_default().to_string_lossy();
        assert!(!name.contains(".tbn-") && !name.ends_with(".tmp"), "left {path:?}");
        let real = path.canonicalize().unwrap_or_else(|_| path.clone());
        assert!(before.contains(&path) || real.starts_with(&out), "wrote {path:?} outside {out:?}");
    }
});
