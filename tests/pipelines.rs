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
    let out = tbn_in(
        dir,
        &[
            input.to_str().unwrap(),
            output,
            "--backend",
            "cpu",
            "--overwrite",
        ],
    );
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
                    let angle = tbn::tangents::angle_degrees(*a, *b);
                    assert!(
                        angle <= 0.01 && a[3] == b[3],
                        "{here}: primitive {primitive} corner {corner}: {a:?} against {b:?} ({angle} degrees)"
                    );
                }
            }
            checked += 1;
        }
    }
    assert_eq!(checked, 6);
}
