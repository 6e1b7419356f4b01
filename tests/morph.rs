//! Morph-target tangents: the tangents of each fully morphed mesh on the base's split, as
//! TANGENT displacements. Library level against bevy_mikktspace run on each morphed mesh, and
//! through the command line: validator-clean output whose base-plus-displacement tangents are
//! the morphed mesh's, the same bits on the GPU (`--verify`), and a folding target reported.

mod common;
mod fixtures;

use serde_json::json;
use tbn::{morph, Algorithm, Mesh};

/// A smooth target: the torus bulged and twisted (positions only).
fn bulge(mesh: &Mesh) -> Vec<[f32; 3]> {
    mesh.positions
        .iter()
        .map(|p| {
            let a = 0.4 * p[2];
            [
                p[0] * (1.0 + 0.3 * p[2]) - p[1] * a.sin(),
                p[1] + 0.2 * p[0] * p[0],
                0.5 * p[2],
            ]
        })
        .zip(&mesh.positions)
        .map(|(q, p)| [q[0] - p[0], q[1] - p[1], q[2] - p[2]])
        .collect()
}

/// A folding target: every vertex on the +x side mirrored through the plane x = 0 (normals
/// kept), so the faces around x = 0 fold over and the morphed mesh splits where the base does not.
fn fold(mesh: &Mesh) -> Vec<[f32; 3]> {
    mesh.positions
        .iter()
        .map(|p| {
            if p[0] > 0.0 {
                [-2.0 * p[0], 0.0, 0.0]
            } else {
                [0.0; 3]
            }
        })
        .collect()
}

/// A target with normals: positions stretched 1.5x along z, and each normal displacement the
/// change to the stretched surface's normal (n scaled by 1/1.5 in z, renormalised).
fn stretch(mesh: &Mesh) -> (Vec<[f32; 3]>, Vec<[f32; 3]>) {
    let normals = mesh.normals.as_ref().expect("smooth normals");
    let positions = mesh
        .positions
        .iter()
        .map(|p| [0.0, 0.0, 0.5 * p[2]])
        .collect();
    let turned = normals
        .iter()
        .map(|n| {
            let m = glam::Vec3::new(n[0], n[1], n[2] / 1.5).normalize();
            [m.x - n[0], m.y - n[1], m.z - n[2]]
        })
        .collect();
    (positions, turned)
}

/// The tangent of each corner after the target: base plus displacement, with the base's w.
fn morphed_corners(base: &tbn::Tangents, target: &morph::TargetTangents) -> Vec<[f32; 4]> {
    base.indices
        .iter()
        .map(|&v| {
            let (t, d) = (base.tangents[v as usize], target.displacements[v as usize]);
            [t[0] + d[0], t[1] + d[1], t[2] + d[2], t[3]]
        })
        .collect()
}

#[test]
fn target_tangents_are_the_morphed_meshs_on_the_base_split() {
    let base_mesh = tbn::generate::mirrored_torus(48, 24);
    for algorithm in [Algorithm::Mikktspace, Algorithm::Lengyel] {
        let base = algorithm.compute_cpu(&base_mesh, "torus").unwrap();
        let displacement = bulge(&base_mesh);
        let morphed_mesh = morph::morphed_mesh(&base_mesh, &displacement, None, false);
        let morphed = algorithm.compute_cpu(&morphed_mesh, "bulged").unwrap();
        let target = morph::displacements(&base, &morphed);
        assert_eq!(target.displacements.len(), base.tangents.len());
        assert_eq!(
            (target.split_disagreements, target.handedness_changes),
            (0, 0),
            "{algorithm:?}"
        );
        let ours = morphed_corners(&base, &target);
        // Against tbn on the morphed mesh, corner by corner.
        for (c, &v) in morphed.indices.iter().enumerate() {
            let angle = tbn::angle_degrees(ours[c], morphed.tangents[v as usize]);
            assert!(angle <= 0.01, "{algorithm:?} corner {c}: {angle} degrees");
        }
        if algorithm == Algorithm::Mikktspace {
            // Against bevy_mikktspace (byte-exact MikkTSpace) on the morphed mesh.
            let oracle = common::mikktspace_oracle(&morphed_mesh);
            let agreement = common::Agreement::measure(&ours, &oracle, |_| true);
            assert!(agreement.share_within_001() >= 0.999, "{agreement:?}");
            assert_eq!(agreement.w_agree, agreement.w_counted, "{agreement:?}");
        }
    }
}

#[test]
fn a_folding_target_keeps_the_base_split_and_says_so() {
    let base_mesh = tbn::generate::mirrored_torus(24, 12);
    let base = Algorithm::Mikktspace
        .compute_cpu(&base_mesh, "torus")
        .unwrap();
    let morphed_mesh = morph::morphed_mesh(&base_mesh, &fold(&base_mesh), None, false);
    let morphed = Algorithm::Mikktspace
        .compute_cpu(&morphed_mesh, "folded")
        .unwrap();
    let target = morph::displacements(&base, &morphed);
    let overridden = target.split_disagreements + target.handedness_changes;
    assert!(
        overridden > 0,
        "the fold changes nothing the base's split keeps"
    );
    // Where neither happens, the displaced tangent is the morphed mesh's.
    let ours = morphed_corners(&base, &target);
    let mut exact = 0;
    for (c, &v) in morphed.indices.iter().enumerate() {
        let theirs = morphed.tangents[v as usize];
        if theirs[3] == ours[c][3] && tbn::angle_degrees(ours[c], theirs) <= 0.01 {
            exact += 1;
        }
    }
    assert!(exact * 2 > ours.len(), "{exact} of {}", ours.len());
}

/// A glTF of the mirrored torus with two morph targets (bulge, fold) and weights, from tbn's own
/// generated file.
fn morph_gltf(dir: &std::path::Path) -> std::path::PathBuf {
    let mesh = tbn::generate::mirrored_torus(24, 12).with_smooth_normals();
    let mut blob: Vec<u8> = Vec::new();
    let mut views = Vec::new();
    let mut push = |bytes: &[u8]| {
        while blob.len() % 4 != 0 {
            blob.push(0);
        }
        views.push(json!({ "buffer": 0, "byteOffset": blob.len(), "byteLength": bytes.len() }));
        blob.extend_from_slice(bytes);
        views.len() - 1
    };
    let uvs = tbn_formats::flip_v(&mesh.uvs);
    let v = mesh.vertex_count();
    let p = push(bytemuck::cast_slice(&mesh.positions));
    let n = push(bytemuck::cast_slice(mesh.normals.as_ref().unwrap()));
    let t = push(bytemuck::cast_slice(&uvs));
    let i = push(bytemuck::cast_slice(&mesh.indices));
    let bounds = |d: &[[f32; 3]]| {
        let min: Vec<f32> = (0..3)
            .map(|k| d.iter().map(|x| x[k]).fold(f32::MAX, f32::min))
            .collect();
        let max: Vec<f32> = (0..3)
            .map(|k| d.iter().map(|x| x[k]).fold(f32::MIN, f32::max))
            .collect();
        (min, max)
    };
    let (bulge, fold) = (bulge(&mesh), fold(&mesh));
    let b = push(bytemuck::cast_slice(&bulge));
    let f = push(bytemuck::cast_slice(&fold));
    // Target 2 moves positions and normals, as AnimatedMorphCube's do: the torus stretched
    // along z, its normals turned to match. (A target TANGENT needs a base TANGENT, which this
    // file has not: the validator says MESH_PRIMITIVE_MORPH_TARGET_NO_BASE_ACCESSOR.)
    let (stretch, turn) = stretch(&mesh);
    let s = push(bytemuck::cast_slice(&stretch));
    let r = push(bytemuck::cast_slice(&turn));
    let (smin, smax) = bounds(&stretch);
    let (pmin, pmax) = bounds(&mesh.positions);
    let (bmin, bmax) = bounds(&bulge);
    let (fmin, fmax) = bounds(&fold);
    use base64::Engine as _;
    let doc = json!({
        "asset": { "version": "2.0" },
        "scenes": [{ "nodes": [0] }], "nodes": [{ "mesh": 0 }],
        "meshes": [{
            "primitives": [{
                "attributes": { "POSITION": 0, "NORMAL": 1, "TEXCOORD_0": 2 },
                "indices": 3,
                "targets": [
                    { "POSITION": 4 },
                    { "POSITION": 5 },
                    { "POSITION": 6, "NORMAL": 7 }
                ]
            }],
            "weights": [0.5, 0.0, 0.25]
        }],
        "buffers": [{
            "byteLength": blob.len(),
            "uri": format!("data:application/octet-stream;base64,{}", base64::engine::general_purpose::STANDARD.encode(&blob)),
        }],
        "bufferViews": views,
        "accessors": [
            { "bufferView": p, "componentType": 5126, "count": v, "type": "VEC3", "min": pmin, "max": pmax },
            { "bufferView": n, "componentType": 5126, "count": v, "type": "VEC3" },
            { "bufferView": t, "componentType": 5126, "count": v, "type": "VEC2" },
            { "bufferView": i, "componentType": 5125, "count": mesh.indices.len(), "type": "SCALAR" },
            { "bufferView": b, "componentType": 5126, "count": v, "type": "VEC3", "min": bmin, "max": bmax },
            { "bufferView": f, "componentType": 5126, "count": v, "type": "VEC3", "min": fmin, "max": fmax },
            { "bufferView": s, "componentType": 5126, "count": v, "type": "VEC3", "min": smin, "max": smax },
            { "bufferView": r, "componentType": 5126, "count": v, "type": "VEC3" }
        ]
    });
    let path = dir.join("morph.gltf");
    std::fs::write(&path, serde_json::to_vec(&doc).unwrap()).unwrap();
    path
}

#[test]
fn the_command_line_writes_target_tangents_the_morphed_mesh_has() {
    let dir = tempfile::tempdir().unwrap();
    let input = morph_gltf(dir.path());
    fixtures::assert_valid(std::slice::from_ref(&input));
    let out = fixtures::tbn_in(dir.path(), &["morph.gltf", "out.glb", "--backend", "cpu"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(
        stderr.contains("morph target 1: folds the mesh"),
        "{stderr}"
    );
    assert!(!stderr.contains("morph target 0: folds"), "{stderr}");
    let output = dir.path().join("out.glb");
    fixtures::assert_valid(std::slice::from_ref(&output));
    // Read back: base TANGENT plus target 0's displacement is tbn's tangent of the mesh moved
    // by target 0, corner by corner.
    let scene = tbn_formats::load(&output, &Default::default()).unwrap();
    let primitive = &scene.primitives[0];
    let base = primitive.tangents.as_ref().unwrap();
    for k in [0, 2] {
        let target = &primitive.targets[k];
        let decode = |semantic: &str| -> Option<Vec<[f32; 3]>> {
            let a = target.iter().find(|a| a.semantic == semantic)?;
            Some(bytemuck::pod_collect_to_vec(&a.data))
        };
        let (moved, turned) = (decode("POSITION").unwrap(), decode("NORMAL"));
        let tangent_displacement = decode("TANGENT").unwrap();
        assert!(
            tangent_displacement.iter().any(|d| *d != [0.0; 3]),
            "target {k}"
        );
        let morphed_mesh = morph::morphed_mesh(&primitive.mesh, &moved, turned.as_deref(), false);
        let morphed = Algorithm::Mikktspace
            .compute_cpu(&morphed_mesh, "morphed")
            .unwrap();
        for (c, &v) in primitive.mesh.indices.iter().enumerate() {
            let (t, d) = (base[v as usize], tangent_displacement[v as usize]);
            let ours = [t[0] + d[0], t[1] + d[1], t[2] + d[2], t[3]];
            let theirs = morphed.tangents[morphed.indices[c] as usize];
            let angle = tbn::angle_degrees(ours, theirs);
            assert!(
                angle <= 0.01 && ours[3] == theirs[3],
                "target {k} corner {c}: {angle} degrees"
            );
        }
    }
    let written = fixtures::glb_json(&output);
    let targets = &written["meshes"][0]["primitives"][0]["targets"];
    for k in 0..3 {
        let accessor = &written["accessors"][targets[k]["TANGENT"].as_u64().unwrap() as usize];
        assert_eq!(
            (
                accessor["type"].as_str(),
                accessor["componentType"].as_u64()
            ),
            (Some("VEC3"), Some(5126))
        );
    }
    // The GPU gives the same bits, targets included.
    if common::gpu().is_some() {
        let out = fixtures::tbn_in(
            dir.path(),
            &[
                "morph.gltf",
                "gpu.glb",
                "--backend",
                "gpu",
                "--verify",
                "-q",
            ],
        );
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        // And with a hardware GPU's rounding simulated: the targets' displacements within the
        // hardware tolerance.
        let out = std::process::Command::new(fixtures::tbn_exe())
            .args([
                "morph.gltf",
                "gpu.glb",
                "--overwrite",
                "--backend",
                "gpu",
                "--verify",
                "-q",
            ])
            .current_dir(dir.path())
            .env("TBN_SIMULATE_GPU_ULPS", "3")
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
}

#[test]
fn preview_shows_a_chosen_target_at_a_weight() {
    let Some(gpu) = common::gpu() else { return };
    drop(gpu);
    let dir = tempfile::tempdir().unwrap();
    morph_gltf(dir.path());
    let render = |name: &str, extra: &[&str]| {
        let mut args = vec!["preview", "morph.gltf", "-o", name, "--size", "256x256"];
        args.extend(extra);
        let out = fixtures::tbn_in(dir.path(), &args);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        std::fs::read(dir.path().join(name)).unwrap()
    };
    let rest = render("rest.png", &[]);
    assert_eq!(
        render("zero.png", &["--target", "0", "--weight", "0"]),
        rest
    );
    assert_ne!(
        render("bulged.png", &["--target", "0", "--weight", "1"]),
        rest
    );
    let out = fixtures::tbn_in(
        dir.path(),
        &["preview", "morph.gltf", "-o", "none.png", "--target", "5"],
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no primitive has morph target 5"));
}

#[test]
fn target_tangents_follow_the_base_policy_kept_unless_overwrite() {
    let dir = tempfile::tempdir().unwrap();
    morph_gltf(dir.path());
    let run = |args: &[&str]| {
        let out = fixtures::tbn_in(dir.path(), args);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    };
    // Authored: Lengyel's tangents, targets included. Then MikkTSpace over that file, without
    // and with --overwrite, and straight from the untangented file.
    run(&[
        "morph.gltf",
        "lengyel.glb",
        "--backend",
        "cpu",
        "--algorithm",
        "lengyel",
    ]);
    run(&["lengyel.glb", "kept.glb", "--backend", "cpu"]);
    run(&[
        "lengyel.glb",
        "replaced.glb",
        "--backend",
        "cpu",
        "--overwrite",
    ]);
    run(&["morph.gltf", "mikktspace.glb", "--backend", "cpu"]);
    let target_tangents = |name: &str| -> Vec<Vec<u8>> {
        let scene = tbn_formats::load(&dir.path().join(name), &Default::default()).unwrap();
        scene.primitives[0]
            .targets
            .iter()
            .map(|t| {
                t.iter()
                    .find(|a| a.semantic == "TANGENT")
                    .expect("a target TANGENT")
                    .data
                    .clone()
            })
            .collect()
    };
    assert_eq!(target_tangents("kept.glb"), target_tangents("lengyel.glb"));
    assert_eq!(
        target_tangents("replaced.glb"),
        target_tangents("mikktspace.glb")
    );
    assert_ne!(
        target_tangents("replaced.glb"),
        target_tangents("lengyel.glb")
    );
    fixtures::assert_valid(&[dir.path().join("kept.glb"), dir.path().join("replaced.glb")]);
}

/// A target that moves a few vertices (a dent) gets TANGENT displacements written sparse over
/// zeros (most rows are zero), not a dense array of zeros; the validator accepts the file and
/// the displacements read back as computed.
#[test]
fn mostly_zero_target_tangents_are_written_sparse() {
    use base64::Engine as _;
    let dir = tempfile::tempdir().unwrap();
    let path = morph_gltf(dir.path());
    let mut doc: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    let v = doc["accessors"][0]["count"].as_u64().unwrap() as usize;
    let mut dent = vec![[0.0f32; 3]; v];
    for d in dent.iter_mut().take(12) {
        *d = [0.0, 0.0, -0.05];
    }
    let bytes: &[u8] = bytemuck::cast_slice(&dent);
    doc["buffers"].as_array_mut().unwrap().push(json!({
        "byteLength": bytes.len(),
        "uri": format!("data:application/octet-stream;base64,{}", base64::engine::general_purpose::STANDARD.encode(bytes)),
    }));
    doc["bufferViews"]
        .as_array_mut()
        .unwrap()
        .push(json!({ "buffer": 1, "byteLength": bytes.len() }));
    let view = doc["bufferViews"].as_array().unwrap().len() - 1;
    doc["accessors"].as_array_mut().unwrap().push(json!({
        "bufferView": view, "componentType": 5126, "count": v, "type": "VEC3",
        "min": [0.0, 0.0, -0.05], "max": [0.0, 0.0, 0.0]
    }));
    let dent_accessor = doc["accessors"].as_array().unwrap().len() - 1;
    doc["meshes"][0]["primitives"][0]["targets"][0]["POSITION"] = dent_accessor.into();
    std::fs::write(&path, serde_json::to_vec(&doc).unwrap()).unwrap();
    let out = fixtures::tbn_in(
        dir.path(),
        &["morph.gltf", "out.glb", "--backend", "cpu", "-q"],
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let written = fixtures::glb_json(&dir.path().join("out.glb"));
    let targets = &written["meshes"][0]["primitives"][0]["targets"];
    let dented = &written["accessors"][targets[0]["TANGENT"].as_u64().unwrap() as usize];
    assert!(dented.get("bufferView").is_none(), "{dented}");
    let moved = dented["sparse"]["count"].as_u64().unwrap() as usize;
    assert!(
        moved > 0 && moved * 2 <= dented["count"].as_u64().unwrap() as usize,
        "{dented}"
    );
    let bulged = &written["accessors"][targets[1]["TANGENT"].as_u64().unwrap() as usize];
    assert!(
        bulged.get("bufferView").is_some(),
        "a target moving most rows stays dense: {bulged}"
    );
    if let Some(report) = fixtures::validate(&[dir.path().join("out.glb")]) {
        assert_eq!(report[0].1, 0, "{:?}", report[0].2);
    }
}
