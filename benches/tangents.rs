//! `cargo bench`: tbn against the tools people use, in one run. Not part of the test suite.
//!
//! For generated meshes (a smooth sphere, a noisy grid, a mirrored grid, the noisy grid
//! unindexed: every corner its own vertex) of 10k to 4M
//! triangles (10M with `TBN_BENCH_MAX=10000000`) and the corpus files, it measures for both algorithms the CPU reference single- and
//! multi-threaded, the GPU backend (upload, each pass, download from timestamp queries), the
//! peers (meshoptimizer 1.3's `meshopt_generateTangents` through the `meshopt` crate, in its
//! MikkTSpace-compatible and default modes, single-threaded as it is; `bevy_mikktspace`, a port
//! of the MikkTSpace C code, the byte-exact reference), and a floor (reading the inputs and
//! writing the outputs once), every method alternated round by round, best of five, and the
//! agreement of tbn's and bevy's MikkTSpace with meshopt's compatible mode (within 0.01
//! degrees, w). Then the command line end to end on a 1M-triangle .glb next to
//! `gltf-transform tangents` when `node_modules/.bin/gltf-transform` exists, with peak memory
//! (`TBN_BENCH_NO_END_TO_END=1` skips that part).
//! Prints a table (million triangles per second, ratio to the peer, ratio to the floor) and
//! writes it as JSON to target/bench.json. `TBN_BENCH_MAX` sets the largest size (4M by
//! default, so the run stays under 10 minutes on two cores).

#[path = "../tests/common/mod.rs"]
mod common;
#[path = "../tests/fixtures/mod.rs"]
mod fixtures;

use std::path::Path;
use std::process::Command;
use std::time::Instant;
use tbn::Mesh;

/// Reading every input once and writing one tangent per vertex: the memory-bandwidth floor.
fn floor(mesh: &Mesh) -> f32 {
    let mut sum = 0f32;
    for p in &mesh.positions {
        sum += p[0];
    }
    for uv in &mesh.uvs {
        sum += uv[0];
    }
    for n in mesh.normals.iter().flatten() {
        sum += n[0];
    }
    sum += mesh.indices.iter().map(|&i| i as f32).sum::<f32>();
    let out = vec![[sum, 0.0, 0.0, 1.0]; mesh.vertex_count()];
    std::hint::black_box(&out);
    sum
}

/// `mesh` with every corner its own vertex (copies identical in position, normal and uv), as
/// exporters that write unindexed triangles give it: everything welds.
fn unindexed(mesh: &Mesh) -> Mesh {
    let each = |values: &[[f32; 3]]| mesh.indices.iter().map(|&v| values[v as usize]).collect();
    Mesh {
        positions: each(&mesh.positions),
        uvs: mesh.indices.iter().map(|&v| mesh.uvs[v as usize]).collect(),
        normals: mesh.normals.as_deref().map(each),
        indices: (0..mesh.indices.len() as u32).collect(),
    }
}

struct Row {
    algorithm: tbn::Algorithm,
    mesh: String,
    triangles: usize,
    cpu1: f64,
    cpu: f64,
    gpu: Option<(f64, tbn::gpu::GpuTimings)>,
    peer: f64,
    meshopt: f64,
    meshopt_default: f64,
    floor: f64,
    /// The lowest and highest per-round ratio of meshopt compatible's time to tbn's on one
    /// thread and on all (each round runs both, one after the other).
    spread: [(f64, f64); 2],
    /// Shares of corners of tbn's (and bevy's) tangents within 0.01 degrees of meshopt
    /// Compatible's, and with its w (mikktspace rows).
    agreement: Option<[f64; 4]>,
}

/// Per corner of `result`.
fn per_corner(result: &tbn::Tangents) -> Vec<[f32; 4]> {
    result
        .indices
        .iter()
        .map(|&v| result.tangents[v as usize])
        .collect()
}

/// Shares of corners within 0.01 degrees of `reference`, and with its w.
fn agreement(ours: &[[f32; 4]], reference: &[[f32; 4]]) -> [f64; 2] {
    let n = ours.len().max(1) as f64;
    let within = ours
        .iter()
        .zip(reference)
        .filter(|(a, b)| common::angle_degrees(**a, **b) <= 0.01)
        .count();
    let w = ours
        .iter()
        .zip(reference)
        .filter(|(a, b)| a[3] == b[3])
        .count();
    [within as f64 / n, w as f64 / n]
}

/// Both algorithms' rows for one mesh. Every method runs once per round, in turn, so that a
/// change in the host's load touches all of them alike; each keeps its best round.
fn measure(
    name: &str,
    mesh: &Mesh,
    gpu: Option<&tbn::gpu::Gpu>,
    single: &rayon::ThreadPool,
) -> Vec<Row> {
    // Best of five up to 1M triangles (one run of a 1M mesh varies by 10-20 % on a shared
    // machine), the same count for every column; three at 4M, two from 10M on.
    let runs = match mesh.triangle_count() {
        n if n >= 10_000_000 => 2,
        n if n >= 4_000_000 => 3,
        _ => 5,
    };
    let normals = tbn::normals::input_normals(mesh);
    let unit = tbn::normals::unit_normals(mesh);
    let algorithms = [tbn::Algorithm::Mikktspace, tbn::Algorithm::Lengyel];
    // Seconds per method: bevy, meshopt compatible, meshopt default, floor, then per algorithm
    // cpu x1, cpu, gpu.
    let mut best = [f64::INFINITY; 10];
    // This round's seconds per method, for the per-round ratios.
    let mut round = [f64::INFINITY; 10];
    let mut ratios: [Vec<f64>; 4] = Default::default();
    let mut timings = [None, None];
    let mut gpu_failed = [false; 2];
    // Times the call that makes a method's output, not the freeing of it (nor of the output
    // of its round before): every output is dropped after its clock stops.
    fn time<T>(
        slot: usize,
        best: &mut [f64; 10],
        round: &mut [f64; 10],
        f: impl FnOnce() -> T,
    ) -> T {
        let started = Instant::now();
        let output = std::hint::black_box(f());
        round[slot] = started.elapsed().as_secs_f64();
        best[slot] = best[slot].min(round[slot]);
        output
    }
    let (mut meshopt_result, mut bevy_result, mut tbn_result) = (Vec::new(), Vec::new(), None);
    for _ in 0..runs {
        // An assignment drops the round before's output after its right side ran.
        bevy_result = time(0, &mut best, &mut round, || {
            common::bevy_tangents(mesh, &normals)
        });
        meshopt_result = time(1, &mut best, &mut round, || {
            common::meshopt_tangents(mesh, &unit, true)
        });
        drop(time(2, &mut best, &mut round, || {
            common::meshopt_tangents(mesh, &unit, false)
        }));
        time(3, &mut best, &mut round, || floor(mesh));
        for (k, algorithm) in algorithms.into_iter().enumerate() {
            let result = time(4 + 3 * k, &mut best, &mut round, || {
                single.install(|| algorithm.compute_cpu(mesh, name).unwrap())
            });
            if k == 0 {
                tbn_result = Some(result);
            }
            drop(time(5 + 3 * k, &mut best, &mut round, || {
                algorithm.compute_cpu(mesh, name).unwrap()
            }));
            // A mesh past the device's limits (mikktspace on lavapipe past about 3.4M
            // triangles: 29 scratch words per face in three 128 MiB windows) has no GPU figure.
            if let Some(gpu) = gpu.filter(|_| !gpu_failed[k]) {
                let started = Instant::now();
                match gpu.compute(mesh, algorithm, name) {
                    Ok((_, t)) => {
                        let seconds = started.elapsed().as_secs_f64();
                        if seconds < best[6 + 3 * k] {
                            best[6 + 3 * k] = seconds;
                            timings[k] = Some(t);
                        }
                    }
                    Err(e) => {
                        eprintln!("{name} {}: no GPU figure: {e}", algorithm.name());
                        gpu_failed[k] = true;
                    }
                }
            }
            ratios[2 * k].push(round[1] / round[4 + 3 * k]);
            ratios[2 * k + 1].push(round[1] / round[5 + 3 * k]);
        }
    }
    let spread = |r: &[f64]| {
        let low = r.iter().copied().fold(f64::INFINITY, f64::min);
        (low, r.iter().copied().fold(0.0, f64::max))
    };
    let ours = per_corner(tbn_result.as_ref().expect("at least one run"));
    let [tbn_within, tbn_w] = agreement(&ours, &meshopt_result);
    let [bevy_within, bevy_w] = agreement(&bevy_result, &meshopt_result);
    algorithms
        .into_iter()
        .enumerate()
        .map(|(k, algorithm)| Row {
            algorithm,
            mesh: name.to_string(),
            triangles: mesh.triangle_count(),
            cpu1: best[4 + 3 * k],
            cpu: best[5 + 3 * k],
            gpu: timings[k].take().map(|t| (best[6 + 3 * k], t)),
            peer: best[0],
            meshopt: best[1],
            meshopt_default: best[2],
            floor: best[3],
            spread: [spread(&ratios[2 * k]), spread(&ratios[2 * k + 1])],
            agreement: (k == 0).then_some([tbn_within, tbn_w, bevy_within, bevy_w]),
        })
        .collect()
}

fn mtps(triangles: usize, seconds: f64) -> f64 {
    triangles as f64 / seconds / 1e6
}

/// Runs of each end-to-end command.
const E2E_RUNS: usize = 5;

/// Runs a command [`E2E_RUNS`] times; the median seconds and the largest peak RSS in MB, or
/// None when it fails.
fn timed(program: &str, args: &[&str], dir: &Path) -> Option<(f64, f64)> {
    let mut runs = (0..E2E_RUNS)
        .map(|_| timed_once(program, args, dir))
        .collect::<Option<Vec<_>>>()?;
    runs.sort_by(|a, b| a.0.total_cmp(&b.0));
    let peak = runs.iter().map(|r| r.1).fold(0.0, f64::max);
    Some((runs[E2E_RUNS / 2].0, peak))
}

/// Runs a command under `/usr/bin/time -f %M`; returns (seconds, peak RSS in MB) or None.
fn timed_once(program: &str, args: &[&str], dir: &Path) -> Option<(f64, f64)> {
    let started = Instant::now();
    let out = Command::new("/usr/bin/time")
        .args(["-f", "%M", program])
        .args(args)
        .current_dir(dir)
        .output()
        .ok()?;
    let seconds = started.elapsed().as_secs_f64();
    if !out.status.success() {
        eprintln!(
            "{program} failed: {}",
            String::from_utf8_lossy(&out.stderr)
                .lines()
                .last()
                .unwrap_or("")
        );
        return None;
    }
    let kb: f64 = String::from_utf8_lossy(&out.stderr)
        .lines()
        .last()?
        .trim()
        .parse()
        .ok()?;
    Some((seconds, kb / 1024.0))
}

fn main() {
    let max: usize = std::env::var("TBN_BENCH_MAX")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(4_000_000);
    let gpu = tbn::gpu::Gpu::new(&Default::default())
        .map_err(|e| eprintln!("no GPU backend: {e}"))
        .ok();
    let device = gpu
        .as_ref()
        .map_or("none".to_string(), |g| g.info().name.clone());
    let single = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let mut rows = Vec::new();
    for &size in [10_000usize, 100_000, 1_000_000, 4_000_000, 10_000_000]
        .iter()
        .filter(|&&s| s <= max)
    {
        let side = |per_cell: f64| ((size as f64 / per_cell).sqrt().round() as u32).max(2);
        let shapes = [
            ("sphere", tbn::generate::uv_sphere(side(1.0), side(4.0))),
            (
                "noisy grid",
                tbn::generate::grid(side(2.0), 4.0, false).with_smooth_normals(),
            ),
            (
                "mirrored grid",
                tbn::generate::grid(side(2.0), 1.0, true).with_smooth_normals(),
            ),
            (
                "unindexed grid",
                unindexed(&tbn::generate::grid(side(2.0), 4.0, false).with_smooth_normals()),
            ),
        ];
        for (shape, mesh) in shapes {
            let measured = measure(
                &format!("{shape} {}k", size / 1000),
                &mesh,
                gpu.as_ref(),
                &single,
            );
            eprintln!(
                "measured {} ({} triangles)",
                measured[0].mesh,
                mesh.triangle_count()
            );
            rows.extend(measured);
        }
    }
    let corpus = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
    for file in [
        "NormalTangentMirrorTest/NormalTangentMirrorTest.glb",
        "NormalTangentTest/NormalTangentTest.glb",
        "obj/spot/spot_triangulated.obj",
        "obj/materialx/teapot.obj",
    ] {
        if let Ok(scene) = tbn_formats::load(&corpus.join(file), &Default::default()) {
            let mesh = &scene.primitives[0].mesh;
            rows.extend(measure(
                file.rsplit('/').next().unwrap_or(file),
                mesh,
                gpu.as_ref(),
                &single,
            ));
        }
    }

    let mut json_rows = Vec::new();
    for algorithm in [tbn::Algorithm::Mikktspace, tbn::Algorithm::Lengyel] {
        println!(
            "\ntbn bench, {} algorithm, device: {device}, {} threads",
            algorithm.name(),
            rayon::current_num_threads()
        );
        println!(
            "{:<28} {:>10} | {:>7} {:>7} {:>7} {:>7} {:>7} {:>7} {:>7} | {:>6} {:>11} {:>6} {:>11} {:>6} {:>6} | {:>7} {:>7} | {:>7} {:>7}",
            "mesh",
            "triangles",
            "cpu x1",
            "cpu",
            "gpu",
            "mo-c",
            "mo",
            "bevy",
            "floor",
            "x1/moc",
            "(rounds)",
            "cpu/mo",
            "(rounds)",
            "cpu/bv",
            "cpu/fl",
            "<.01deg",
            "w",
            "ns/tri",
            "gpu ns"
        );
        let range = |(low, high): (f64, f64)| format!("{low:.2}-{high:.2}");
        for r in rows.iter().filter(|r| r.algorithm == algorithm) {
            let gpu_s = r.gpu.as_ref().map(|g| g.0);
            let share = |k: usize| {
                r.agreement
                    .map_or("-".into(), |a| format!("{:.2}%", 100.0 * a[k]))
            };
            println!(
            "{:<28} {:>10} | {:>7.2} {:>7.2} {:>7} {:>7.2} {:>7.2} {:>7.2} {:>7.1} | {:>6.2} {:>11} {:>6.2} {:>11} {:>6.2} {:>6.1} | {:>7} {:>7} | {:>7.1} {:>7}",
            r.mesh,
            r.triangles,
            mtps(r.triangles, r.cpu1),
            mtps(r.triangles, r.cpu),
            gpu_s.map_or("-".into(), |s| format!("{:.2}", mtps(r.triangles, s))),
            mtps(r.triangles, r.meshopt),
            mtps(r.triangles, r.meshopt_default),
            mtps(r.triangles, r.peer),
            mtps(r.triangles, r.floor),
            r.meshopt / r.cpu1,
            range(r.spread[0]),
            r.meshopt / r.cpu,
            range(r.spread[1]),
            r.peer / r.cpu,
            r.cpu / r.floor,
            share(0),
            share(1),
            r.cpu * 1e9 / r.triangles as f64,
            gpu_s.map_or("-".into(), |s| format!("{:.0}", s * 1e9 / r.triangles as f64)),
        );
            json_rows.push(serde_json::json!({
            "algorithm": r.algorithm.name(), "mesh": r.mesh, "triangles": r.triangles,
            "seconds": { "cpu_single": r.cpu1, "cpu": r.cpu, "gpu": gpu_s, "bevy_mikktspace": r.peer,
                         "meshopt_compatible": r.meshopt, "meshopt_default": r.meshopt_default, "floor": r.floor },
            "meshopt_compatible_over_tbn_per_round": {
                "single": [r.spread[0].0, r.spread[0].1], "all_threads": [r.spread[1].0, r.spread[1].1] },
            "agreement_with_meshopt_compatible": r.agreement.map(|a| serde_json::json!({
                "tbn_within_0_01_deg": a[0], "tbn_w": a[1], "bevy_within_0_01_deg": a[2], "bevy_w": a[3] })),
            "gpu_passes_ms": r.gpu.as_ref().map(|(_, t)| {
                let mut passes = serde_json::Map::new();
                passes.insert("upload".into(), t.upload.into());
                for stage in &t.stages {
                    passes.insert(stage.name.into(), stage.milliseconds.into());
                }
                passes.insert("download".into(), t.download.into());
                passes
            }),
        }));
        }
    }
    println!("(cpu x1 .. floor: million triangles per second; mo-c, mo: meshoptimizer 1.3 compatible and default modes, one thread; x1/moc, cpu/mo: tbn on one thread and on all cores against meshopt compatible, best round against best round, and (rounds) the lowest and highest ratio within one round; cpu/bv: against bevy_mikktspace; cpu/fl: CPU time over the floor; <.01deg, w: corners of tbn's mikktspace within 0.01 degrees of meshopt compatible, and with its w; gpu: compute including transfers)");

    // End to end on a 1M-triangle .glb, next to gltf-transform.
    let dir = tempfile::tempdir().unwrap();
    let mut end_to_end = serde_json::Value::Null;
    // TBN_BENCH_NO_END_TO_END=1 (the device pack) skips it.
    let end_to_end_wanted = std::env::var("TBN_BENCH_NO_END_TO_END").map_or(true, |v| v != "1");
    if max >= 1_000_000 && end_to_end_wanted {
        let tbn = fixtures::tbn_exe().to_str().expect("a UTF-8 target path");
        let status = Command::new(tbn)
            .args(["generate", "torus", "in.glb", "--triangles", "1000000"])
            .current_dir(dir.path())
            .output()
            .unwrap();
        assert!(status.status.success());
        let ours_default = timed(tbn, &["in.glb", "out-default.glb", "-q"], dir.path());
        let ours_cpu = timed(
            tbn,
            &["in.glb", "out-cpu.glb", "--backend", "cpu", "-q"],
            dir.path(),
        );
        let ours_gpu = timed(
            tbn,
            &["in.glb", "out-gpu.glb", "--backend", "gpu", "-q"],
            dir.path(),
        );
        let ours_lengyel = timed(
            tbn,
            &[
                "in.glb",
                "out-l.glb",
                "--backend",
                "cpu",
                "--algorithm",
                "lengyel",
                "-q",
            ],
            dir.path(),
        );
        let gltf_transform =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("node_modules/.bin/gltf-transform");
        let theirs = gltf_transform
            .exists()
            .then(|| {
                timed(
                    gltf_transform.to_str().unwrap(),
                    &["tangents", "in.glb", "out-gt.glb"],
                    dir.path(),
                )
            })
            .flatten();
        println!("\nend to end, 1M-triangle torus .glb (parse, compute, write):");
        println!("(median of {E2E_RUNS} runs each, largest peak)");
        for (name, m) in [
            ("tbn (default backend)", ours_default),
            ("tbn --backend cpu", ours_cpu),
            ("tbn --backend gpu", ours_gpu),
            ("tbn cpu, lengyel", ours_lengyel),
            ("gltf-transform tangents", theirs),
        ] {
            match m {
                Some((s, mb)) => println!("  {name:<26} {s:>7.2} s  {mb:>7.0} MB peak"),
                None => println!("  {name:<26} not run (missing)"),
            }
        }
        end_to_end = serde_json::json!({ "runs": E2E_RUNS, "tbn_default": ours_default, "tbn_cpu": ours_cpu, "tbn_gpu": ours_gpu, "tbn_cpu_lengyel": ours_lengyel, "gltf_transform": theirs });
    }
    let report = serde_json::json!({ "device": device, "threads": rayon::current_num_threads(), "rows": json_rows, "end_to_end_1m": end_to_end });
    // TBN_BENCH_OUT: where the device pack wants it.
    let path = std::env::var_os("TBN_BENCH_OUT")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("target/bench.json"));
    std::fs::write(&path, serde_json::to_vec_pretty(&report).unwrap()).unwrap();
    println!("\nwritten {}", path.display());
}
