//! GPU versus CPU: every generated fixture and every corpus mesh, under the validation layers
//! (core or synchronization, from TBN_VALIDATION); chunked bindings and dispatches; the staging
//! path; twenty identical runs; and a 10-million-triangle mesh.

mod common;

use tbn::generate;
use tbn::gpu::{Gpu, LimitOverrides};
use tbn::{Algorithm, Mesh, Tangents};

const ALGORITHMS: [Algorithm; 2] = [Algorithm::Mikktspace, Algorithm::Lengyel];

/// Dispatches of one unchunked run: 14 lengyel passes, 23 mikktspace passes.
fn passes(algorithm: Algorithm) -> u32 {
    // The shared adjacency (count, 3 scan passes, scatter, sort; the input check rides on
    // them), then the algorithm's own passes.
    match algorithm {
        Algorithm::Lengyel => 14,
        Algorithm::Mikktspace => 23,
        other => panic!("no pass count for {}", other.name()),
    }
}

/// The tolerance the README documents for `--verify`.
const MAX_DEGREES: f64 = 0.001;

fn fixtures() -> Vec<(String, Mesh)> {
    let mut all_uvs_equal = generate::grid(8, 1.0, false);
    all_uvs_equal
        .uvs
        .iter_mut()
        .for_each(|uv| *uv = [0.25, 0.75]);
    let mut slivers = generate::grid(12, 0.0, true);
    for p in slivers.positions.iter_mut().step_by(3) {
        p[1] *= 1e-6;
    }
    let mut tiny_charts = generate::uv_sphere(24, 12);
    tiny_charts
        .uvs
        .iter_mut()
        .for_each(|uv| *uv = [uv[0] * 1e-6, uv[1] * 1e-6]);
    let mut isolated = generate::mirrored_torus(8, 6);
    isolated.positions.push([5.0, 5.0, 5.0]);
    isolated.uvs.push([0.0, 0.0]);
    isolated.normals.as_mut().unwrap().push([0.0, 1.0, 0.0]);
    // Every corner its own vertex, and every fifth vertex's copies with a zero normal: each
    // copy keeps its own (repaired) normal and welds with no other.
    let mut zeroed = generate::mirrored_torus(16, 8).with_smooth_normals();
    for normal in zeroed.normals.as_mut().unwrap().iter_mut().step_by(5) {
        *normal = [0.0; 3];
    }
    let zeroed = common::unindexed(&zeroed);
    // A disc whose centre has 40 corners: sort_normals takes its long-row path for it.
    let rim = 40u32;
    let mut fan = Mesh {
        positions: vec![[0.0, 0.0, 0.0]],
        uvs: vec![[0.5, 0.5]],
        ..Mesh::default()
    };
    for i in 0..=rim {
        let (sin, cos) = (i as f32 * std::f32::consts::TAU / rim as f32).sin_cos();
        fan.positions.push([cos, sin, 0.0]);
        fan.uvs.push([0.5 + 0.5 * cos, 0.5 + 0.5 * sin]);
        if i < rim {
            fan.indices.extend_from_slice(&[0, i + 1, i + 2]);
        }
    }
    vec![
        ("torus".into(), generate::mirrored_torus(64, 32)),
        ("fan of 40".into(), fan),
        ("sphere".into(), generate::uv_sphere(48, 24)),
        (
            "pole-row sphere (degenerate pole triangles)".into(),
            common::pole_row_sphere(16, 32),
        ),
        ("grid".into(), generate::grid(40, 0.0, false)),
        ("noisy grid".into(), generate::grid(40, 8.0, false)),
        ("mirrored grid".into(), generate::grid(41, 3.0, true)),
        ("all UVs equal".into(), all_uvs_equal),
        ("slivers".into(), slivers),
        ("tiny UV charts".into(), tiny_charts),
        ("isolated vertex".into(), isolated),
        ("unindexed, zero normals".into(), zeroed),
    ]
}

fn corpus_meshes() -> Vec<(String, Mesh)> {
    let files = common::corpus_mesh_files();
    assert!(
        files.len() >= 15,
        "expected the corpus meshes, found {}",
        files.len()
    );
    files
        .iter()
        .flat_map(|path| {
            let scene = tbn_formats::load(path, &Default::default()).unwrap();
            scene
                .primitives
                .into_iter()
                .map(|p| (p.label, p.mesh))
                .collect::<Vec<_>>()
        })
        .collect()
}

/// Compares one GPU result with the CPU reference; returns the number of bit-identical vertices.
fn assert_agrees(name: &str, cpu: &Tangents, gpu: &Tangents) -> usize {
    assert_eq!(
        cpu.indices, gpu.indices,
        "{name}: different index buffers (splits)"
    );
    assert_eq!(cpu.source, gpu.source, "{name}: different split vertices");
    assert_eq!(cpu.stats, gpu.stats, "{name}: different counts");
    let mut identical = 0;
    for (v, (a, b)) in cpu.tangents.iter().zip(&gpu.tangents).enumerate() {
        assert_eq!(a[3], b[3], "{name}: w differs at vertex {v}");
        let angle = common::angle_degrees(*a, *b);
        assert!(
            angle <= MAX_DEGREES,
            "{name}: vertex {v}: {angle} degrees ({a:?} vs {b:?})"
        );
        identical += usize::from(a.map(f32::to_bits) == b.map(f32::to_bits));
    }
    identical
}

fn run(
    gpu: &Gpu,
    algorithm: Algorithm,
    name: &str,
    mesh: &Mesh,
    overrides: &LimitOverrides,
) -> Tangents {
    let (tangents, _) = gpu.compute_with(mesh, algorithm, name, overrides).unwrap();
    common::assert_no_validation_messages(gpu);
    tangents
}

#[test]
fn gpu_matches_cpu_on_every_fixture_and_corpus_mesh() {
    let Some(gpu) = common::gpu() else { return };
    for algorithm in ALGORITHMS {
        let (mut identical, mut total) = (0, 0);
        for (name, mesh) in fixtures().into_iter().chain(corpus_meshes()) {
            let cpu = algorithm.compute_cpu(&mesh, &name).unwrap();
            let out = run(&gpu, algorithm, &name, &mesh, &LimitOverrides::default());
            identical += assert_agrees(&format!("{name} ({algorithm:?})"), &cpu, &out);
            total += cpu.tangents.len();
        }
        eprintln!(
            "{}: {identical} of {total} vertices bit-identical on {}",
            algorithm.name(),
            gpu.info().name
        );
    }
}

#[test]
fn adjacency_rows_filed_out_of_order_give_identical_bits() {
    let Some(gpu) = common::gpu() else { return };
    let reversed = LimitOverrides {
        reverse_adjacency_rows: true,
        ..Default::default()
    };
    for algorithm in ALGORITHMS {
        for (name, mesh) in fixtures() {
            let in_order = run(&gpu, algorithm, &name, &mesh, &LimitOverrides::default());
            let out_of_order = run(&gpu, algorithm, &name, &mesh, &reversed);
            assert_eq!(in_order, out_of_order, "{name} ({algorithm:?})");
        }
    }
}

#[test]
fn chunked_bindings_and_dispatches_give_identical_bits() {
    let Some(gpu) = common::gpu() else { return };
    // Sized so that every binding fits three windows of 96 KiB (mikktspace's face scratch is
    // 116 bytes per face) and some need more than one.
    chunked_runs(&gpu, Algorithm::Lengyel, &generate::mirrored_torus(90, 40));
    chunked_runs(
        &gpu,
        Algorithm::Mikktspace,
        &generate::mirrored_torus(40, 24),
    );
}

fn chunked_runs(gpu: &Gpu, algorithm: Algorithm, mesh: &Mesh) {
    let (whole, whole_timings) = gpu
        .compute_with(mesh, algorithm, "torus", &LimitOverrides::default())
        .unwrap();
    assert_eq!(
        (whole_timings.windows, whole_timings.dispatches),
        (1, passes(algorithm)),
        "one dispatch per pass"
    );
    for overrides in [
        LimitOverrides {
            max_storage_buffer_range: Some(128 * 1024),
            ..Default::default()
        },
        LimitOverrides {
            max_work_group_count: Some(7),
            ..Default::default()
        },
        LimitOverrides {
            max_storage_buffer_range: Some(96 * 1024),
            max_work_group_count: Some(1),
            force_staging: true,
            ..Default::default()
        },
    ] {
        let (chunked, timings) = gpu
            .compute_with(mesh, algorithm, "torus", &overrides)
            .unwrap();
        common::assert_no_validation_messages(gpu);
        assert_eq!(whole, chunked, "{algorithm:?} {overrides:?}");
        if overrides.max_storage_buffer_range.is_some() {
            assert!(
                timings.windows > 1,
                "{overrides:?} should need several windows"
            );
        }
        if overrides.max_work_group_count.is_some() {
            assert!(
                timings.dispatches > passes(algorithm),
                "{overrides:?} should need several dispatches"
            );
        }
    }
}

#[test]
fn exact_window_boundaries() {
    let Some(gpu) = common::gpu() else { return };
    // The face scratch holds 8 words per face (lengyel) or 29 (mikktspace): with windows of
    // exactly half of it, a third of it, and 256 bytes either side, the faces land on, just
    // inside and just past window edges.
    let mesh = generate::mirrored_torus(40, 24);
    for (algorithm, words) in [(Algorithm::Lengyel, 8), (Algorithm::Mikktspace, 29)] {
        let face_bytes = 4 * words * mesh.triangle_count() as u32;
        let reference = run(&gpu, algorithm, "torus", &mesh, &LimitOverrides::default());
        for range in [
            face_bytes / 2,
            face_bytes / 2 + 256,
            face_bytes / 2 - 256,
            face_bytes / 3 + 256,
        ] {
            let overrides = LimitOverrides {
                max_storage_buffer_range: Some(range),
                max_work_group_count: Some(64),
                ..Default::default()
            };
            let (out, timings) = gpu
                .compute_with(&mesh, algorithm, "torus", &overrides)
                .unwrap();
            common::assert_no_validation_messages(&gpu);
            assert!(timings.windows >= 2, "{range}: {timings:?}");
            assert_eq!(reference, out, "{algorithm:?}: window of {range} bytes");
        }
    }
}

#[test]
fn staging_path_gives_identical_bits() {
    let Some(gpu) = common::gpu() else { return };
    let mesh = generate::grid(60, 4.0, true);
    for algorithm in ALGORITHMS {
        let direct = run(&gpu, algorithm, "grid", &mesh, &LimitOverrides::default());
        let staged = run(
            &gpu,
            algorithm,
            "grid",
            &mesh,
            &LimitOverrides {
                force_staging: true,
                ..Default::default()
            },
        );
        assert_eq!(direct, staged);
    }
}

#[test]
fn twenty_runs_are_bitwise_identical() {
    let Some(gpu) = common::gpu() else { return };
    let mesh = generate::uv_sphere(64, 32);
    for algorithm in ALGORITHMS {
        let first = run(&gpu, algorithm, "sphere", &mesh, &LimitOverrides::default());
        for i in 1..20 {
            assert_eq!(
                first,
                run(&gpu, algorithm, "sphere", &mesh, &LimitOverrides::default()),
                "{algorithm:?} run {i}"
            );
        }
    }
}

#[test]
fn bad_meshes_are_refused_before_any_gpu_work() {
    let Some(gpu) = common::gpu() else { return };
    let mut mesh = generate::grid(4, 0.0, false);
    mesh.indices[5] = 1_000;
    let error = gpu
        .compute_with(
            &mesh,
            Algorithm::Mikktspace,
            "bad.obj",
            &LimitOverrides::default(),
        )
        .unwrap_err()
        .to_string();
    assert_eq!(
        error,
        "bad.obj: index 5 is 1000, but there are only 25 vertices"
    );
    common::assert_no_validation_messages(&gpu);
}

/// Runs a generated torus of about `triangles` triangles on the GPU under validation and
/// against the CPU reference; prints the figures and returns the GPU timings.
fn large_torus(algorithm: Algorithm, triangles: u64) -> Option<tbn::gpu::GpuTimings> {
    let gpu = common::gpu()?;
    let mesh = generate::torus_with_triangles(triangles);
    assert!(mesh.triangle_count() as u64 >= triangles);
    let name = format!("{}M torus ({})", triangles / 1_000_000, algorithm.name());
    let started = std::time::Instant::now();
    let (out, timings) = gpu
        .compute_with(&mesh, algorithm, &name, &LimitOverrides::default())
        .unwrap();
    let gpu_seconds = started.elapsed().as_secs_f64();
    common::assert_no_validation_messages(&gpu);
    let started = std::time::Instant::now();
    let cpu = algorithm.compute_cpu(&mesh, &name).unwrap();
    let cpu_seconds = started.elapsed().as_secs_f64();
    let identical = assert_agrees(&name, &cpu, &out);
    eprintln!(
        "{name}: {} triangles, GPU {gpu_seconds:.2} s ({timings:?}), CPU {cpu_seconds:.2} s, {identical}/{} bit-identical",
        mesh.triangle_count(),
        out.tangents.len()
    );
    Some(timings)
}

/// Ten million triangles on lavapipe (lengyel: mikktspace's scratch of 29 words per face does not
/// fit lavapipe's three 128 MiB windows past 3.4M triangles): needs several windows and several
/// dispatches of 65535 workgroups. Release builds only (a debug build of the CPU comparison
/// takes minutes).
#[test]
#[cfg_attr(debug_assertions, ignore = "run with cargo test --release")]
fn ten_million_triangles() {
    let Some(timings) = large_torus(Algorithm::Lengyel, 10_000_000) else {
        return;
    };
    assert!(
        timings.windows > 1 && timings.dispatches > passes(Algorithm::Lengyel),
        "{timings:?}"
    );
}

/// Three million triangles with mikktspace on lavapipe, near its three-window limit (29 scratch
/// words per face): several windows and chunked dispatches, against the CPU twin. Release only.
#[test]
#[cfg_attr(debug_assertions, ignore = "run with cargo test --release")]
fn three_million_triangles_mikktspace() {
    let Some(timings) = large_torus(Algorithm::Mikktspace, 3_000_000) else {
        return;
    };
    assert!(
        timings.windows > 1 && timings.dispatches > passes(Algorithm::Mikktspace),
        "{timings:?}"
    );
}
