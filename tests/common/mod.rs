//! Helpers shared by the integration tests: the GPU (with validation, never skipped silently),
//! the corpus folder, and comparisons.
#![allow(dead_code)]

use std::path::PathBuf;
use tbn::gpu::{ContextOptions, Gpu, Validation};

/// The validation mode the suite runs under: `TBN_VALIDATION=off|core|sync` (default core).
pub fn validation() -> Validation {
    match std::env::var("TBN_VALIDATION").as_deref() {
        Ok("off") => Validation::Off,
        Ok("sync") => Validation::Synchronization,
        _ => Validation::Core,
    }
}

/// A GPU backend with validation on, or `None` (said out loud) when there is no Vulkan
/// device. With `TBN_REQUIRE_GPU=1` (CI) a missing device fails the test instead.
pub fn gpu() -> Option<Gpu> {
    match Gpu::new(&ContextOptions {
        device: None,
        validation: validation(),
    }) {
        Ok(gpu) => Some(gpu),
        Err(e) => {
            if std::env::var("TBN_REQUIRE_GPU").is_ok_and(|v| v == "1") {
                panic!("TBN_REQUIRE_GPU=1 but no usable Vulkan device: {e}");
            }
            eprintln!("SKIPPED: no usable Vulkan device ({e}); set TBN_REQUIRE_GPU=1 to make this a failure");
            None
        }
    }
}

/// Fails the test when the validation layers said anything.
pub fn assert_no_validation_messages(gpu: &Gpu) {
    let messages = gpu.take_messages();
    assert!(
        messages.is_empty(),
        "{} validation message(s):\n{}",
        messages.len(),
        messages.join("\n")
    );
}

/// `../shared/data`, or a panic that says where it was looked for.
pub fn corpus() -> PathBuf {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data");
    assert!(
        root.is_dir(),
        "the corpus folder {} is missing (tests read ../shared/data)",
        root.display()
    );
    root
}

#[allow(unused_imports)]
pub use tbn::lengyel::angle_degrees;

/// Every .obj, .gltf and .glb under `../shared/data`, sorted.
pub fn corpus_mesh_files() -> Vec<PathBuf> {
    let mut files = Vec::new();
    let mut stack = vec![corpus()];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                stack.push(path);
            } else if matches!(
                path.extension().and_then(|e| e.to_str()),
                Some("obj" | "glb" | "gltf")
            ) {
                files.push(path);
            }
        }
    }
    files.sort();
    files
}
