//! The mikktspace CPU twin against the independent oracle (`bevy_mikktspace`, a port of the
//! original C code) and the expected answers in tests/data.

mod common;
mod fixtures;

use common::{mikktspace_oracle, Agreement};
use tbn::mikktspace::{self, DEGENERATE, GROUP_WITH_ANY};
use tbn::Mesh;
use tbn_formats::{self as io, Limits};

/// Output tangent of every corner (index order).
fn per_corner(result: &tbn::Tangents) -> Vec<[f32; 4]> {
    result
        .indices
        .iter()
        .map(|&v| result.tangents[v as usize])
        .collect()
}

/// Whether corner `c`'s face has a tangent of its own (w is only defined there).
fn ordinary_corner(mesh: &Mesh) -> impl Fn(usize) -> bool + '_ {
    let view = tbn::MeshView::from(mesh);
    let infos: Vec<_> = (0..mesh.triangle_count())
        .map(|f| mikktspace::face_info(view.positions, view.uvs, view.indices, f))
        .collect();
    move |c| infos[c / 3].flags & (DEGENERATE | GROUP_WITH_ANY) == 0
}

/// MikkTSpace's value for a corner that no group reached: `(1, 0, 0)`, `w = -1`, whatever the
/// normal (not orthogonal to it in general). tbn gives the orthonormal fallback there, as it
/// does where MikkTSpace returns a zero vector.
const UNREACHED: [f32; 4] = [1.0, 0.0, 0.0, -1.0];

/// Compares tbn's per-corner output with `reference`: corners the reference left unreached on
/// faces without a tangent of their own must carry tbn's fallback; every other corner counts for
/// the angle criterion, and corners of ordinary faces for w.
fn agreement(
    name: &str,
    mesh: &Mesh,
    reference: &[[f32; 4]],
    unreached_value: [f32; 4],
) -> Agreement {
    agreement_with(name, mesh, reference, unreached_value, true)
}

/// [`agreement`]; with `well_conditioned` false, corners whose face tangent lies within 8
/// degrees of the vertex normal, or where the reference sum cancelled to a zero vector, are left
/// out: there the tangent is rounding noise, so an oracle fed normals one ulp off answers
/// something else (a zero vector, or any direction).
fn agreement_with(
    name: &str,
    mesh: &Mesh,
    reference: &[[f32; 4]],
    unreached_value: [f32; 4],
    well_conditioned: bool,
) -> Agreement {
    let ours = per_corner(
        &tbn::Algorithm::Mikktspace
            .compute_cpu(mesh, "test")
            .unwrap(),
    );
    let ordinary = ordinary_corner(mesh);
    let normals = tbn::normals::unit_normals(mesh);
    // MikkTSpace's answer is no tangent at all: its default on corners no group reached, or a
    // zero vector where every face tangent is parallel to the normal (inconsistent normals).
    let unreached = |c: usize| {
        let r = reference[c];
        (!ordinary(c) && r == unreached_value) || r[..3] == [0.0; 3]
    };
    let mut kept_ours = Vec::new();
    let mut kept_reference = Vec::new();
    let mut kept_ordinary = Vec::new();
    let mut unreached_count = 0;
    for c in 0..ours.len() {
        if !well_conditioned {
            let view = tbn::MeshView::from(mesh);
            let os = mikktspace::face_info(view.positions, view.uvs, view.indices, c / 3).os;
            let n = normals[mesh.indices[c] as usize];
            let parallel = glam::Vec3::from(os).dot(glam::Vec3::from(n)).abs() > 0.99;
            if parallel || reference[c][..3] == [0.0; 3] {
                continue;
            }
        }
        if unreached(c) {
            unreached_count += 1;
            let n = glam::Vec3::from(normals[mesh.indices[c] as usize]);
            let t = glam::Vec3::new(ours[c][0], ours[c][1], ours[c][2]);
            assert_eq!(
                t,
                tbn::math::fallback_tangent(n),
                "{name} corner {c}: flags {}, ours {:?}, reference {r:?}",
                mikktspace::face_info(
                    tbn::MeshView::from(mesh).positions,
                    tbn::MeshView::from(mesh).uvs,
                    &mesh.indices,
                    c / 3
                )
                .flags,
                ours[c],
                r = reference[c]
            );
        } else {
            kept_ours.push(ours[c]);
            kept_reference.push(reference[c]);
            kept_ordinary.push(ordinary(c));
        }
    }
    let a = Agreement::measure(&kept_ours, &kept_reference, |k| kept_ordinary[k]);
    let share = if a.corners == 0 {
        "-".to_string()
    } else {
        format!("{:.3} %", 100.0 * a.share_within_001())
    };
    eprintln!(
        "| {name} | {} | {unreached_count} | {share} | {:.6} | {}/{} |",
        ours.len(),
        a.max_angle,
        a.w_agree,
        a.w_counted,
    );
    a
}

fn assert_agrees(name: &str, a: &Agreement) {
    if a.corners > 0 {
        assert!(a.share_within_001() >= 0.999, "{name}: {a:?}");
    }
    assert_eq!(a.w_agree, a.w_counted, "{name}: {a:?}");
}

#[test]
fn corpus_meshes_agree_with_bevy_mikktspace() {
    eprintln!("| mesh | corners | no MikkTSpace tangent | within 0.01 deg | max deg | w agree (ordinary faces) |");
    for file in common::corpus_mesh_files() {
        let scene = io::load(&file, &Limits::default()).unwrap();
        for primitive in &scene.primitives {
            let short = file.strip_prefix(common::corpus()).unwrap().display();
            let name = format!(
                "{short} ({} primitive {})",
                primitive.mesh_index, primitive.primitive_index
            );
            let oracle = mikktspace_oracle(&primitive.mesh);
            let a = agreement(&name, &primitive.mesh, &oracle, UNREACHED);
            assert_agrees(&name, &a);
        }
    }
}

#[test]
fn generated_meshes_agree_with_bevy_mikktspace() {
    use tbn::generate;
    let mut sliver = generate::grid(8, 0.0, false).with_smooth_normals();
    // Squash some UVs onto lines (zero UV area) and collapse a few faces to slivers.
    for v in (0..sliver.vertex_count()).step_by(7) {
        sliver.uvs[v][1] = sliver.uvs[v.saturating_sub(1)][1];
    }
    for v in (0..sliver.vertex_count()).step_by(11) {
        sliver.positions[v][0] += 1e-4;
    }
    // Scrambled UVs: tangents of neighbouring faces point every way (groups that are not
    // "simple", orientation changes everywhere).
    let mut scrambled = generate::grid(12, 0.3, false).with_smooth_normals();
    let mut state = 12345u32;
    for uv in &mut scrambled.uvs {
        for x in uv.iter_mut() {
            state = state.wrapping_mul(1664525).wrapping_add(1013904223);
            *x = (state >> 8) as f32 / (1 << 24) as f32;
        }
    }
    let meshes = [
        ("scrambled UVs", scrambled),
        ("mirrored torus", generate::mirrored_torus(48, 24)),
        (
            "generated torus (tbn generate)",
            generate::torus_with_triangles(20_000),
        ),
        ("uv sphere with poles", generate::uv_sphere(32, 16)),
        (
            "mirrored grid",
            generate::grid(20, 0.05, true).with_smooth_normals(),
        ),
        (
            "noisy grid",
            generate::grid(20, 0.2, false).with_smooth_normals(),
        ),
        ("slivers and degenerate UVs", sliver),
    ];
    for (name, mesh) in &meshes {
        let oracle = mikktspace_oracle(mesh);
        let a = agreement(name, mesh, &oracle, UNREACHED);
        assert_agrees(name, &a);
    }
}

/// `mesh` with every corner its own vertex (the copies identical in position, normal and uv, as
/// when a second UV set, a colour or a skin weight splits them in a file) and, with `nudge`, the
/// normal of every other copy one ulp off in its largest component (as a normal decoded from
/// compressed storage comes back): MikkTSpace welds the first kind and keeps the second apart.
fn unwelded(mesh: &Mesh, nudge: bool) -> Mesh {
    let mut copies = common::unindexed(&mesh.clone().with_smooth_normals());
    for (c, n) in copies.normals.as_mut().unwrap().iter_mut().enumerate() {
        let largest = (0..3)
            .max_by(|&a, &b| n[a].abs().total_cmp(&n[b].abs()))
            .unwrap();
        if nudge && c % 2 == 1 && n[largest] != 0.0 {
            n[largest] = f32::from_bits(n[largest].to_bits() - 1);
        }
    }
    copies
}

/// MikkTSpace sees only what its callbacks return: vertices equal in position, normal and uv
/// bits are one vertex, whatever else tells them apart, and normals that differ in any bit keep
/// vertices apart even where they normalise to the same vector.
#[test]
fn only_position_normal_and_uv_bits_decide_the_weld() {
    let mut meshes = vec![
        (
            "mirrored torus".to_string(),
            tbn::generate::mirrored_torus(24, 12),
        ),
        ("uv sphere".to_string(), tbn::generate::uv_sphere(24, 12)),
    ];
    meshes.extend(corpus_meshes());
    for (name, mesh) in &meshes {
        for nudge in [false, true] {
            let variant = unwelded(mesh, nudge);
            let name = format!(
                "{name}, unwelded{}",
                if nudge { ", normals nudged" } else { "" }
            );
            let oracle = mikktspace_oracle(&variant);
            let a = agreement_with(&name, &variant, &oracle, UNREACHED, !nudge);
            assert_agrees(&name, &a);
        }
    }
}

/// Every primitive of every corpus file, named by the file's path in the corpus.
fn corpus_meshes() -> Vec<(String, Mesh)> {
    let mut meshes = Vec::new();
    for file in common::corpus_mesh_files() {
        let scene = io::load(&file, &Limits::default()).unwrap();
        let short = file
            .strip_prefix(common::corpus())
            .unwrap()
            .display()
            .to_string();
        meshes.extend(
            scene
                .primitives
                .into_iter()
                .map(|p| (short.clone(), p.mesh)),
        );
    }
    meshes
}

/// `[x, y, z, w]` per corner from a JSON array of numbers.
fn corners_from_flat(values: &serde_json::Value) -> Vec<[f32; 4]> {
    let flat: Vec<f32> = values
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap() as f32)
        .collect();
    flat.chunks_exact(4)
        .map(|c| [c[0], c[1], c[2], c[3]])
        .collect()
}

fn read_json(path: &std::path::Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

#[test]
fn avocado_matches_the_c_reference_output() {
    let dir = common::corpus().join("Avocado/mikktspace-c-reference");
    let scene = io::load(&dir.join("Avocado.obj"), &Limits::default()).unwrap();
    let mesh = &scene.primitives[0].mesh;
    let expected = read_json(&dir.join("Avocado.json"));
    let vlist = expected["vlist"].as_array().unwrap();
    assert_eq!(vlist.len(), mesh.indices.len());
    let mut reference = Vec::new();
    for (c, entry) in vlist.iter().enumerate() {
        let p = mesh.positions[mesh.indices[c] as usize];
        for k in 0..3 {
            let stored = entry["v"][k].as_f64().unwrap() as f32;
            assert!((stored - p[k]).abs() < 1e-5, "corner {c} is another vertex");
        }
        let vx: Vec<f32> = (0..4)
            .map(|k| entry["vx"][k].as_f64().unwrap() as f32)
            .collect();
        reference.push([vx[0], vx[1], vx[2], vx[3]]);
    }
    // The reference is printed with 6 decimals: 0.01 degrees is about 1.7e-4, well above that.
    let a = agreement("Avocado.json (C, 6 decimals)", mesh, &reference, UNREACHED);
    assert_agrees("Avocado", &a);
}

#[test]
fn cubes_match_their_expected_answers() {
    let data = common::corpus();
    let wasm = read_json(&data.join("mikktspace-wasm-cube/expected_tangents.json"));
    let scene = io::load(
        &data.join("mikktspace-wasm-cube/cube.glb"),
        &Limits::default(),
    )
    .unwrap();
    // Raw MikkTSpace output for the stored (v-down) UVs: w is glTF's negated (its constant
    // default for unreached corners too).
    let reference: Vec<[f32; 4]> = corners_from_flat(&wasm["tangents"])
        .into_iter()
        .map(|t| [t[0], t[1], t[2], -t[3]])
        .collect();
    let flipped_default = [1.0, 0.0, 0.0, 1.0];
    let a = agreement(
        "mikktspace-wasm-cube/cube.glb (expected_tangents.json)",
        &scene.primitives[0].mesh,
        &reference,
        flipped_default,
    );
    assert_agrees("wasm cube", &a);

    let crate_cube = read_json(&data.join("obj/mikktspace-crate-cube/expected_tangents.json"));
    let scene = io::load(
        &data.join("obj/mikktspace-crate-cube/cube.obj"),
        &Limits::default(),
    )
    .unwrap();
    let mesh = &scene.primitives[0].mesh;
    let mut reference = vec![[0.0f32; 4]; mesh.indices.len()];
    for entry in crate_cube["results"].as_array().unwrap() {
        let corner =
            entry["face"].as_u64().unwrap() as usize * 3 + entry["vert"].as_u64().unwrap() as usize;
        let t: Vec<f32> = (0..3)
            .map(|k| entry["tangent"][k].as_f64().unwrap() as f32)
            .collect();
        let w = if entry["bitangent_preserves_orientation"].as_bool().unwrap() {
            1.0
        } else {
            -1.0
        };
        reference[corner] = [t[0], t[1], t[2], w];
    }
    let a = agreement(
        "obj/mikktspace-crate-cube/cube.obj",
        mesh,
        &reference,
        UNREACHED,
    );
    assert_agrees("crate cube", &a);
}

/// Found by the property test: two faces of one group with exactly opposite projected tangents
/// (MikkTSpace's sub-groups keep them apart) and a group-with-any corner whose group sum cancels
/// to rounding noise, which must take the fallback instead of a tangent off the tangent plane.
#[test]
fn opposite_members_and_cancelled_sums() {
    let mesh = Mesh {
        positions: vec![
            [0.0, 439.04117, 814.7095],
            [0.0, 0.0, 0.5],
            [0.0, 0.0, 0.0],
            [0.0, 0.5, 0.0],
            [0.0, 0.5, 432.40793],
        ],
        uvs: vec![[1.0, 0.0], [1.0, 1.0], [0.0, 0.0], [0.0, 0.0], [0.0, 1.0]],
        normals: Some(vec![
            [0.0, -0.8479805, -0.9589411],
            [0.0; 3],
            [0.0; 3],
            [0.0; 3],
            [0.0; 3],
        ]),
        indices: vec![
            0, 2, 0, 0, 4, 1, 0, 0, 0, 3, 0, 2, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 3, 4,
        ],
    };
    let out = tbn::Algorithm::Mikktspace
        .compute_cpu(&mesh, "regression")
        .unwrap();
    let normals = tbn::normals::unit_normals(&mesh);
    for (v, t) in out.tangents.iter().enumerate() {
        let n = glam::Vec3::from(normals[out.source[v] as usize]);
        let xyz = glam::Vec3::new(t[0], t[1], t[2]);
        assert!((xyz.length() - 1.0).abs() < 1e-5, "vertex {v}: {t:?}");
        assert!(xyz.dot(n).abs() < 1e-5, "vertex {v}: {t:?} against {n}");
    }
    // Faces 1 and 7 meet at vertex 0 with opposite tangents: each keeps its own, so vertex 0
    // has four output vertices (faces 1, 7, the cancelled group-with-any face 3, and the
    // degenerate faces' corners, which copy face 1's frame in a group of their own).
    assert_eq!(out.source.iter().filter(|&&s| s == 0).count(), 4);
    let f1 = out.tangents[out.indices[3] as usize];
    let f7 = out.tangents[out.indices[21] as usize];
    assert!(common::angle_degrees(f1, f7) > 179.9, "{f1:?} {f7:?}");
    let oracle = mikktspace_oracle(&mesh);
    assert!(common::angle_degrees(f1, oracle[3]) < 0.01);
    assert!(common::angle_degrees(f7, oracle[21]) < 0.01);
}

#[test]
fn generated_and_corpus_meshes_agree_with_meshopt_compatible() {
    use tbn::generate;
    // meshoptimizer 1.3's MikkTSpace-compatible mode, a third oracle. It is close to MikkTSpace,
    // not exact (on the noisy grid about 1 % of corners differ by up to 0.07 degrees; on
    // raylib's cube six corners by 90), so tbn is held to it where it agrees with
    // bevy_mikktspace, the exact port: there tbn must agree too, within 0.01 degrees and in w,
    // on every corner of a face with a tangent of its own.
    let mut meshes = vec![
        (
            "mirrored torus".to_string(),
            generate::mirrored_torus(48, 24),
        ),
        ("uv sphere".to_string(), generate::uv_sphere(64, 32)),
        (
            "noisy grid".to_string(),
            generate::grid(40, 4.0, false).with_smooth_normals(),
        ),
        (
            "mirrored grid".to_string(),
            generate::grid(40, 1.0, true).with_smooth_normals(),
        ),
    ];
    meshes.extend(corpus_meshes());
    eprintln!("| mesh | corners | meshopt within 0.01 deg of bevy | tbn within 0.01 deg of meshopt there | w agree |");
    for (name, mesh) in &meshes {
        let normals = tbn::normals::unit_normals(mesh);
        let meshopt = common::meshopt_tangents(mesh, &normals, true);
        let bevy = common::bevy_tangents(mesh, &normals);
        let ours = per_corner(
            &tbn::Algorithm::Mikktspace
                .compute_cpu(mesh, "test")
                .unwrap(),
        );
        let ordinary = ordinary_corner(mesh);
        let close = |a: [f32; 4], b: [f32; 4]| common::angle_degrees(a, b) <= 0.01 && a[3] == b[3];
        let ordinary_count = (0..ours.len()).filter(|&c| ordinary(c)).count();
        let kept: Vec<usize> = (0..ours.len())
            .filter(|&c| ordinary(c) && close(meshopt[c], bevy[c]))
            .collect();
        if ordinary_count == 0 {
            continue; // no face with a tangent of its own (an OBJ without uvs)
        }
        let pick = |t: &[[f32; 4]]| kept.iter().map(|&c| t[c]).collect::<Vec<_>>();
        let a = Agreement::measure(&pick(&ours), &pick(&meshopt), |_| true);
        eprintln!(
            "| {name} | {ordinary_count} | {:.3} % | {:.3} % (max {:.6} deg) | {}/{} |",
            100.0 * kept.len() as f64 / ordinary_count as f64,
            100.0 * a.share_within_001(),
            a.max_angle,
            a.w_agree,
            a.w_counted
        );
        assert_eq!(a.within_001, a.corners, "{name}: {a:?}");
        assert_eq!(a.w_agree, a.w_counted, "{name}: {a:?}");
        // The comparison covers most corners (raylib's cube, where meshopt strays most: 2/3).
        assert!(
            kept.len() * 2 >= ordinary_count,
            "{name}: meshopt strays from MikkTSpace"
        );
    }
}

/// A glTF (`.glb`) of `mesh` (v-up UVs, written v-down) with a TEXCOORD_1 and a COLOR_0 per
/// vertex from `extra(v)`.
fn glb_of(mesh: &Mesh, extra: impl Fn(usize) -> ([f32; 2], [f32; 4])) -> Vec<u8> {
    let v = mesh.vertex_count();
    let normals = mesh.normals.as_ref().expect("normals");
    let uvs = tbn_formats::flip_v(&mesh.uvs);
    let (uv1, colours): (Vec<[f32; 2]>, Vec<[f32; 4]>) = (0..v).map(extra).unzip();
    let streams: [&[u8]; 6] = [
        bytemuck::cast_slice(&mesh.positions),
        bytemuck::cast_slice(normals),
        bytemuck::cast_slice(&uvs),
        bytemuck::cast_slice(&uv1),
        bytemuck::cast_slice(&colours),
        bytemuck::cast_slice(&mesh.indices),
    ];
    let mut bin = Vec::new();
    let mut views = Vec::new();
    for bytes in streams {
        views.push(
            serde_json::json!({ "buffer": 0, "byteOffset": bin.len(), "byteLength": bytes.len() }),
        );
        bin.extend_from_slice(bytes);
    }
    let (low, high) = mesh
        .positions
        .iter()
        .fold(([f32::MAX; 3], [f32::MIN; 3]), |(lo, hi), p| {
            (
                [lo[0].min(p[0]), lo[1].min(p[1]), lo[2].min(p[2])],
                [hi[0].max(p[0]), hi[1].max(p[1]), hi[2].max(p[2])],
            )
        });
    let doc = serde_json::json!({
        "asset": { "version": "2.0" },
        "scenes": [{ "nodes": [0] }], "nodes": [{ "mesh": 0 }],
        "meshes": [{ "primitives": [{ "attributes": {
            "POSITION": 0, "NORMAL": 1, "TEXCOORD_0": 2, "TEXCOORD_1": 3, "COLOR_0": 4 }, "indices": 5 }] }],
        "buffers": [{ "byteLength": bin.len() }],
        "bufferViews": views,
        "accessors": [
            { "bufferView": 0, "componentType": 5126, "count": v, "type": "VEC3", "min": low, "max": high },
            { "bufferView": 1, "componentType": 5126, "count": v, "type": "VEC3" },
            { "bufferView": 2, "componentType": 5126, "count": v, "type": "VEC2" },
            { "bufferView": 3, "componentType": 5126, "count": v, "type": "VEC2" },
            { "bufferView": 4, "componentType": 5126, "count": v, "type": "VEC4" },
            { "bufferView": 5, "componentType": 5125, "count": mesh.indices.len(), "type": "SCALAR" }
        ]
    });
    fixtures::glb(&doc, &bin)
}

/// The classes exporters write, as files through the binary: vertices equal in position,
/// normal and TEXCOORD_0 that differ only in TEXCOORD_1 and COLOR_0 (THREE.GLTFExporter), and
/// many faces with zero UV area beside ones with area (Blender I/O 1.0). Neither the other
/// attributes nor the zero-area faces change a tangent: the output is the welded file's,
/// corner for corner, and agrees with bevy_mikktspace within 0.01 degrees on 99.9 % of the
/// corners of faces with UV and position area (w on all of them); every other attribute comes
/// out as it went in, corner by corner.
#[test]
fn other_attributes_and_zero_uv_faces_change_no_tangent_in_a_file() {
    let dir = tempfile::tempdir().unwrap();
    let mut mesh = tbn::generate::mirrored_torus(32, 16).with_smooth_normals();
    // A third of the faces squashed to zero UV area (their three corners' UVs made equal on
    // copies of the vertices, as Blender I/O 1.0 writes unmapped faces).
    let mut indices = mesh.indices.clone();
    for f in (0..mesh.triangle_count()).filter(|f| f % 3 == 1) {
        let anchor = mesh.uvs[indices[3 * f] as usize];
        for k in 0..3 {
            let v = indices[3 * f + k] as usize;
            mesh.positions.push(mesh.positions[v]);
            let normal = mesh.normals.as_ref().unwrap()[v];
            mesh.normals.as_mut().unwrap().push(normal);
            mesh.uvs.push(anchor);
            indices[3 * f + k] = (mesh.positions.len() - 1) as u32;
        }
    }
    mesh.indices = indices;
    // Every vertex twice, the copies differing only in TEXCOORD_1 and COLOR_0; faces take
    // the first or the second copy in turn.
    let v = mesh.vertex_count();
    let mut doubled = mesh.clone();
    doubled.positions.extend_from_within(..);
    doubled.uvs.extend_from_within(..);
    doubled.normals.as_mut().unwrap().extend_from_within(..);
    for (c, index) in doubled.indices.iter_mut().enumerate() {
        if (c / 3) % 2 == 1 {
            *index += v as u32;
        }
    }
    let extra = |k: usize| ([(k / v) as f32, 0.5], [1.0, (k / v) as f32, 0.0, 1.0]);
    std::fs::write(
        dir.path().join("welded.glb"),
        glb_of(&mesh, |_| ([0.0, 0.5], [1.0, 0.0, 0.0, 1.0])),
    )
    .unwrap();
    std::fs::write(dir.path().join("doubled.glb"), glb_of(&doubled, extra)).unwrap();
    for name in ["welded", "doubled"] {
        let out = fixtures::tbn_in(
            dir.path(),
            &[
                &format!("{name}.glb"),
                &format!("out-{name}.glb"),
                "--backend",
                "cpu",
            ],
        );
        assert!(out.status.success(), "{}", fixtures::stderr(&out));
    }
    let corners = |name: &str| {
        let scene = io::load(&dir.path().join(name), &Limits::default()).unwrap();
        let p = &scene.primitives[0];
        let tangents = p.tangents.as_ref().expect("a TANGENT");
        p.mesh
            .indices
            .iter()
            .map(|&v| tangents[v as usize])
            .collect::<Vec<_>>()
    };
    let (welded, doubled_out) = (corners("out-welded.glb"), corners("out-doubled.glb"));
    assert!(
        welded == doubled_out,
        "TEXCOORD_1 and COLOR_0 changed a tangent"
    );
    let loaded = io::load(&dir.path().join("welded.glb"), &Limits::default()).unwrap();
    let input = &loaded.primitives[0].mesh;
    let oracle = mikktspace_oracle(input);
    let view = tbn::MeshView::from(input);
    let with_area = |c: usize| {
        let info = mikktspace::face_info(view.positions, view.uvs, view.indices, c / 3);
        info.flags & (DEGENERATE | GROUP_WITH_ANY) == 0
    };
    let kept: Vec<usize> = (0..welded.len()).filter(|&c| with_area(c)).collect();
    assert!(
        kept.len() * 2 > welded.len(),
        "{} corners with area",
        kept.len()
    );
    let pick = |all: &[[f32; 4]]| kept.iter().map(|&c| all[c]).collect::<Vec<_>>();
    let a = Agreement::measure(&pick(&doubled_out), &pick(&oracle), |_| true);
    assert_agrees("doubled file", &a);
    assert_eq!(
        fixtures::corner_elements(&dir.path().join("out-doubled.glb")),
        fixtures::corner_elements(&dir.path().join("doubled.glb")),
        "every other attribute, corner by corner"
    );
}
