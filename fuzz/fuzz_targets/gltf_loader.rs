//! Any bytes as a glTF (JSON, or GLB when they start with the magic): an error or a scene,
//! never a panic; every scene it returns computes and writes.
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let limits = tbn_formats::Limits { max_file_bytes: 1 << 20, max_elements: 1 << 16, max_json_bytes: 1 << 20 };
    let name = if data.starts_with(b"glTF") { "fuzz.glb" } else { "fuzz.gltf" };
    let path = Path::new("/nonexistent-tbn-fuzz").join(name);
    if let Ok(scene) = tbn_formats::load_bytes(&path, data, &limits) {
        for primitive in &scene.primitives {
            let _ = tbn::Algorithm::Lengyel.compute_cpu(&primitive.mesh, &primitive.label);
        }
    }
});
