//! Any bytes as a glTF: when tbn loads them, it computes, writes a `.glb` and a `.gltf`, and both
//! must load again, with tbn and with the independent `gltf` crate, with the same triangles.
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let limits = tbn_formats::Limits { max_file_bytes: 1 << 20, max_elements: 1 << 16, max_json_bytes: 1 << 20 };
    let name = if data.starts_with(b"glTF") { "fuzz.glb" } else { "fuzz.gltf" };
    let path = Path::new("/nonexistent-tbn-fuzz").join(name);
    let Ok(scene) = tbn_formats::load_bytes(&path, data, &limits) else {
        return;
    };
    let results: Vec<tbn::Tangents> = match scene
        .primitives
        .iter()
        .map(|p| tbn::Algorithm::Lengyel.compute_cpu(&p.mesh, &p.label))
        .collect()
    {
        Ok(results) => results,
        Err(_) => return,
    };
    let dir = tempfile::tempdir().expect("a temporary folder");
    for output in ["out.glb", "out.gltf"] {
        let output = dir.path().join(output);
        if tbn_formats::write_gltf(&scene, &results, &output, Default::default()).is_err() {
            continue;
        }
        let again = tbn_formats::load(&output, &tbn_formats::Limits::default())
            .unwrap_or_else(|e| panic!("tbn cannot read its own output: {e}"));
        let triangles = |s: &tbn_formats::Scene| -> usize {
            s.primitives.iter().map(|p| p.mesh.triangle_count()).sum::<usize>()
                + s.copies.iter().map(|c| s.primitives[c.of].mesh.triangle_count()).sum::<usize>()
        };
        assert_eq!(triangles(&again), triangles(&scene));
        if let Err(error) = gltf::import(&output) {
            // The gltf crate calls accessors with no bufferView (valid glTF: zeros, which tbn
            // keeps as the input had them) missing data, and refuses required extensions it
            // was not built for (tbn passes those through); every other complaint is a failure.
            let text = error.to_string();
            let only_zero_filled = text
                .trim_start_matches("invalid glTF: ")
                .split(';')
                .map(str::trim)
                .filter(|part| !part.is_empty())
                .all(|part| {
                    (part.starts_with("accessors[") && part.ends_with("].bufferView: Missing data"))
                        || (part.starts_with("extensionsRequired[") && part.ends_with(": Unsupported extension"))
                });
            assert!(only_zero_filled, "the gltf crate cannot read the output: {text}");
        }
    }
});
