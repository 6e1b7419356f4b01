//! The committed SPIR-V in shaders/spv/ is exactly what glslang makes of the GLSL in shaders/:
//! recompiles every shader with glslangValidator and fails on any difference. The numbers the
//! shaders share with Rust come from `shaders/generated/`, which `gpu::contract`'s test keeps
//! equal to the Rust definitions.

use std::path::Path;
use std::process::Command;

#[test]
fn committed_spirv_matches_the_glsl() {
    let shaders = Path::new(env!("CARGO_MANIFEST_DIR")).join("shaders");
    let out = tempfile::tempdir().unwrap();
    let mut compared = 0;
    for entry in std::fs::read_dir(&shaders).unwrap() {
        let path = entry.unwrap().path();
        if !matches!(
            path.extension().and_then(|e| e.to_str()),
            Some("comp" | "vert" | "frag")
        ) {
            continue;
        }
        let name = path.file_stem().unwrap().to_str().unwrap().to_string();
        let spv = out.path().join(format!("{name}.spv"));
        let status = Command::new("glslangValidator")
            .args(["--quiet", "--target-env", "vulkan1.0", "-o"])
            .arg(&spv)
            .arg(&path)
            .status();
        let status = match status {
            Ok(status) => status,
            Err(e) if std::env::var("TBN_REQUIRE_GLSLANG").is_ok_and(|v| v == "1") => {
                panic!("glslangValidator is required (TBN_REQUIRE_GLSLANG=1): {e}")
            }
            Err(e) => {
                eprintln!("SKIPPED: glslangValidator not found ({e}); install glslang-tools, or set TBN_REQUIRE_GLSLANG=1 to fail");
                return;
            }
        };
        assert!(
            status.success(),
            "glslangValidator failed on {}",
            path.display()
        );
        let fresh = std::fs::read(&spv).unwrap();
        let committed = std::fs::read(shaders.join("spv").join(format!("{name}.spv"))).unwrap();
        assert!(
            fresh == committed,
            "shaders/spv/{name}.spv is stale: run shaders/build.sh and commit the result"
        );
        compared += 1;
    }
    // Every committed module has its source (none is left over from a removed shader).
    let committed = std::fs::read_dir(shaders.join("spv")).unwrap().count();
    assert_eq!(
        compared, committed,
        "shaders/spv holds modules with no GLSL source"
    );
}
