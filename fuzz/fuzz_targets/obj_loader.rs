//! Any bytes as an OBJ file: the loader returns a scene or an error, never panics, and every
//! scene it returns computes.
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let limits = tbn_formats::Limits { max_file_bytes: 1 << 20, max_elements: 1 << 16, max_json_bytes: 1 << 20 };
    // A path in an empty folder: mtllib lookups find nothing.
    if let Ok(scene) = tbn_formats::load_bytes(Path::new("/nonexistent-tbn-fuzz/fuzz.obj"), data, &limits) {
        for primitive in &scene.primitives {
            let _ = tbn::Algorithm::Lengyel.compute_cpu(&primitive.mesh, &primitive.label);
        }
    }
});
