//! The C API from C: compiles tests/c/engine.c with the system compiler against
//! include/tbn.h and libtbn.a, runs it on a mirrored-UV torus (CPU entry points, then the GPU
//! core on the C program's own Vulkan device under the validation layers, core or
//! synchronization from TBN_VALIDATION), and requires its results to be bit-identical to tbn's
//! Rust results. The bad inputs are checked inside the C program (each must give its status).

use std::path::{Path, PathBuf};
use std::process::Command;
use tbn_core::gpu::{ContextOptions, Gpu, Validation};
use tbn_core::{Algorithm, Mesh, Tangents};

/// `target/<profile>`, where cargo puts libtbn.a.
fn profile_dir() -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    exe.parent().unwrap().parent().unwrap().to_path_buf()
}

/// engine.c built against libtbn.a, or the program `TBN_C_ENGINE` names (the device pack's,
/// built where the pack was made).
fn compile(out: &Path) -> PathBuf {
    if let Some(engine) = std::env::var_os("TBN_C_ENGINE") {
        return PathBuf::from(engine);
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let library = profile_dir().join("libtbn.a");
    assert!(
        library.is_file(),
        "{} is missing: build it with cargo build -p tbn-capi",
        library.display()
    );
    let program = out.join("engine");
    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".into());
    let output = Command::new(&cc)
        .args(["-std=c11", "-Wall", "-Wextra", "-Werror", "-O1", "-I"])
        .arg(root.join("include"))
        .arg(root.join("capi/tests/c/engine.c"))
        .arg(&library)
        .args(["-lpthread", "-ldl", "-lm", "-o"])
        .arg(&program)
        .output()
        .unwrap_or_else(|e| panic!("cannot run the C compiler {cc}: {e}"));
    assert!(
        output.status.success(),
        "{cc} failed:\n{}",
        String::from_utf8_lossy(&output.stderr)
    );
    program
}

/// The mesh file engine.c reads.
fn write_mesh(mesh: &Mesh, path: &Path) {
    let normals = mesh.normals.as_ref().unwrap();
    let mut bytes = Vec::new();
    bytes.extend((mesh.vertex_count() as u32).to_le_bytes());
    bytes.extend((mesh.triangle_count() as u32).to_le_bytes());
    for ((position, normal), uv) in mesh.positions.iter().zip(normals).zip(&mesh.uvs) {
        for x in position.iter().chain(normal).chain(uv) {
            bytes.extend(x.to_le_bytes());
        }
    }
    for i in &mesh.indices {
        bytes.extend(i.to_le_bytes());
    }
    std::fs::write(path, bytes).unwrap();
}

/// Reads engine.c's results.bin.
struct Reader(Vec<u8>, usize);

impl Reader {
    fn words(&mut self, n: usize) -> Vec<u32> {
        let words = self.0[self.1..self.1 + 4 * n]
            .chunks_exact(4)
            .map(|b| u32::from_le_bytes(b.try_into().unwrap()))
            .collect();
        self.1 += 4 * n;
        words
    }

    /// A split result: count, tangents, indices, sources.
    fn split(&mut self, index_count: usize) -> (Vec<u32>, Vec<u32>, Vec<u32>) {
        let count = self.words(1)[0] as usize;
        (
            self.words(4 * count),
            self.words(index_count),
            self.words(count),
        )
    }
}

fn tangent_bits(t: &Tangents) -> Vec<u32> {
    t.tangents
        .as_flattened()
        .iter()
        .map(|x| x.to_bits())
        .collect()
}

fn per_corner_bits(t: &Tangents) -> Vec<u32> {
    t.indices
        .iter()
        .flat_map(|&v| t.tangents[v as usize].map(f32::to_bits))
        .collect()
}

#[test]
fn a_c_engine_gets_the_rust_results_bit_for_bit_and_every_bad_input_its_status() {
    let dir = tempfile::tempdir().unwrap();
    let mut mesh = tbn_core::generate::mirrored_torus(24, 12);
    mesh.normals = Some(tbn_core::normals::input_normals(&mesh).into_owned());
    write_mesh(&mesh, &dir.path().join("mesh.bin"));
    let program = compile(dir.path());
    let validation = std::env::var("TBN_VALIDATION").unwrap_or_else(|_| "core".into());
    let run = Command::new(&program)
        .arg(dir.path().join("mesh.bin"))
        .arg(dir.path().join("results.bin"))
        .env("TBN_VALIDATION", &validation)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout);
    let stderr = String::from_utf8_lossy(&run.stderr);
    if !run.status.success()
        && stderr.contains("no Vulkan")
        && !std::env::var("TBN_REQUIRE_GPU").is_ok_and(|v| v == "1")
    {
        eprintln!("SKIPPED: no Vulkan device for the C engine ({stderr})");
        return;
    }
    println!("{stdout}");
    assert!(run.status.success(), "engine.c failed:\n{stdout}\n{stderr}");

    let n = mesh.indices.len();
    let mikktspace = tbn_core::Algorithm::Mikktspace
        .compute_cpu(&mesh, "torus")
        .unwrap();
    let lengyel = tbn_core::Algorithm::Lengyel
        .compute_cpu(&mesh, "torus")
        .unwrap();
    let mut results = Reader(std::fs::read(dir.path().join("results.bin")).unwrap(), 0);
    assert_eq!(
        results.words(4 * n),
        per_corner_bits(&mikktspace),
        "CPU mikktspace"
    );
    assert_eq!(
        results.words(4 * n),
        per_corner_bits(&lengyel),
        "CPU lengyel"
    );
    let split = results.split(n);
    assert_eq!(
        split,
        (
            tangent_bits(&mikktspace),
            mikktspace.indices.clone(),
            mikktspace.source.clone()
        ),
        "CPU split"
    );
    assert!(
        mikktspace.stats.split_vertices > 0,
        "a mirrored mesh splits"
    );

    let gpu = Gpu::new(&ContextOptions {
        device: None,
        validation: Validation::Core,
        graphics: false,
    })
    .expect("the C engine ran on a device, so the Rust one can too");
    for algorithm in [Algorithm::Mikktspace, Algorithm::Lengyel] {
        let (expected, _) = gpu.compute(&mesh, algorithm, "torus").unwrap();
        assert_eq!(
            results.split(n),
            (
                tangent_bits(&expected),
                expected.indices.clone(),
                expected.source.clone()
            ),
            "GPU {algorithm:?}"
        );
    }
    assert_eq!(
        results.1,
        results.0.len(),
        "results.bin has more than expected"
    );
    assert!(gpu.take_messages().is_empty());
}
