//! Tests of the CPU reference itself: analytic cases, invariants on generated meshes, mirror-seam
//! splitting, fallbacks, determinism across thread counts, and the expected answers in
//! tests/data.

mod common;

use glam::Vec3;
use tbn::lengyel::vertex_tangent_space_matrix;
use tbn::{generate, normals};
use tbn::{Mesh, MeshProblem, Tangents};

fn quad(uvs: [[f32; 2]; 4]) -> Mesh {
    Mesh {
        positions: vec![
            [0.0, 0.0, 0.0],
            [2.0, 0.0, 0.0],
            [2.0, 1.0, 0.0],
            [0.0, 1.0, 0.0],
        ],
        uvs: uvs.to_vec(),
        normals: Some(vec![[0.0, 0.0, 1.0]; 4]),
        indices: vec![0, 1, 2, 0, 2, 3],
    }
}

/// Checks the invariants every output must satisfy, with the normals the math used.
fn assert_invariants(mesh: &Mesh, out: &Tangents) {
    let normals = normals::unit_normals(mesh);
    assert_eq!(out.tangents.len(), out.source.len());
    for (v, t) in out.tangents.iter().enumerate() {
        assert!(
            t.iter().all(|c| c.is_finite()),
            "vertex {v}: {t:?} not finite"
        );
        let xyz = Vec3::new(t[0], t[1], t[2]);
        assert!(
            (xyz.length() - 1.0).abs() < 1e-5,
            "vertex {v}: length {}",
            xyz.length()
        );
        let n = Vec3::from(normals[out.source[v] as usize]);
        assert!(
            xyz.dot(n).abs() < 1e-5,
            "vertex {v}: not orthogonal to n (dot {})",
            xyz.dot(n)
        );
        assert!(t[3] == 1.0 || t[3] == -1.0, "vertex {v}: w = {}", t[3]);
    }
    for (f, tri) in out.indices.chunks_exact(3).enumerate() {
        let w: Vec<f32> = tri.iter().map(|&i| out.tangents[i as usize][3]).collect();
        assert!(
            w.iter().all(|&x| x == w[0]),
            "face {f}: corners disagree on w {w:?}"
        );
        for (k, &i) in tri.iter().enumerate() {
            assert_eq!(
                out.source[i as usize],
                mesh.indices[f * 3 + k],
                "face {f} corner {k} changed vertex"
            );
        }
    }
}

#[test]
fn a_flat_quad_gives_known_tangents_and_the_seed_matrix() {
    let out = tbn::Algorithm::Lengyel
        .compute_cpu(
            &quad([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]),
            "quad",
        )
        .unwrap();
    assert_eq!(out.tangents, vec![[1.0, 0.0, 0.0, 1.0]; 4]);
    assert_eq!(out.stats.split_vertices, 0);
    let vm = vertex_tangent_space_matrix([0.0, 0.0, 1.0], out.tangents[0]);
    assert_eq!(vm.row(0), Vec3::X);
    assert_eq!(vm.row(1), Vec3::Z);
    assert_eq!(vm.row(2), Vec3::Y, "bitangent = cross(n, t) * w");
}

#[test]
fn rotated_uvs_rotate_the_tangent() {
    // u runs along +y and v along -x: the tangent is +y and w = +1.
    let out = tbn::Algorithm::Lengyel
        .compute_cpu(
            &quad([[0.0, 1.0], [0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]),
            "quad",
        )
        .unwrap();
    for t in &out.tangents {
        assert!(
            common::angle_degrees(*t, [0.0, 1.0, 0.0, 1.0]) < 1e-5,
            "{t:?}"
        );
        assert_eq!(t[3], 1.0, "cross(n, t) = cross(z, y) = -x = b");
    }
}

#[test]
fn a_mirrored_pair_splits_the_shared_edge() {
    // Two triangles sharing the edge 1-2; the right one has its u mirrored.
    let mesh = Mesh {
        positions: vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [1.0, 1.0, 0.0],
            [2.0, 0.0, 0.0],
        ],
        uvs: vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 0.0]],
        normals: Some(vec![[0.0, 0.0, 1.0]; 4]),
        indices: vec![0, 1, 2, 1, 3, 2],
    };
    let out = tbn::Algorithm::Lengyel.compute_cpu(&mesh, "pair").unwrap();
    assert_eq!(out.stats.mirrored_faces, 1);
    assert_eq!(out.stats.split_vertices, 2, "both shared vertices split");
    assert_eq!(out.source, vec![0, 1, 2, 3, 1, 2]);
    assert_eq!(out.indices, vec![0, 1, 2, 4, 3, 5]);
    assert_eq!(out.tangents[0], [1.0, 0.0, 0.0, 1.0]);
    assert_eq!(out.tangents[3], [-1.0, 0.0, 0.0, -1.0]);
    assert_invariants(&mesh, &out);
}

#[test]
fn det_zero_triangle_gets_the_fallback() {
    let mut mesh = quad([[0.5, 0.5]; 4]);
    mesh.indices.truncate(3);
    let out = tbn::Algorithm::Lengyel
        .compute_cpu(&mesh, "degenerate")
        .unwrap();
    assert_eq!(out.stats.degenerate_faces, 1);
    assert_eq!(
        out.stats.fallback_vertices, 4,
        "three corners and the isolated vertex 3"
    );
    // Duff et al. for n = +z gives +x.
    assert_eq!(out.tangents[0], [1.0, 0.0, 0.0, 1.0]);
    assert_invariants(&mesh, &out);
}

#[test]
fn degenerate_faces_take_their_neighbours_orientation() {
    // A mirrored (w = -1) quad plus a zero-area sliver on its edge: the sliver joins w = -1.
    let mut mesh = quad([[1.0, 0.0], [0.0, 0.0], [0.0, 1.0], [1.0, 1.0]]);
    mesh.indices.extend_from_slice(&[0, 1, 1]);
    let out = tbn::Algorithm::Lengyel
        .compute_cpu(&mesh, "sliver")
        .unwrap();
    assert_eq!(out.stats.degenerate_faces, 1);
    assert_eq!(out.stats.split_vertices, 0);
    assert!(out.tangents.iter().all(|t| t[3] == -1.0));
    assert_invariants(&mesh, &out);
}

#[test]
fn fallback_is_unit_and_orthogonal_for_many_normals() {
    for i in 0..2000 {
        let a = i as f32 * 0.77;
        let b = (i as f32 * 0.31).sin() * std::f32::consts::FRAC_PI_2;
        let n = Vec3::new(a.cos() * b.cos(), a.sin() * b.cos(), b.sin()).normalize();
        for n in [n, -n, Vec3::Z, -Vec3::Z, Vec3::X] {
            let t = tbn::math::fallback_tangent(n);
            assert!(
                (t.length() - 1.0).abs() < 1e-5 && t.dot(n).abs() < 1e-5,
                "n {n:?} gave {t:?}"
            );
        }
    }
}

#[test]
fn generated_meshes_satisfy_the_invariants() {
    let meshes = [
        ("torus", generate::mirrored_torus(40, 20)),
        ("sphere", generate::uv_sphere(32, 16)),
        ("grid", generate::grid(30, 0.0, false)),
        ("noisy grid", generate::grid(30, 5.0, false)),
        ("mirrored grid", generate::grid(31, 2.0, true)),
    ];
    for (name, mesh) in meshes {
        let out = tbn::Algorithm::Lengyel.compute_cpu(&mesh, name).unwrap();
        assert_invariants(&mesh, &out);
        assert_eq!(out.stats.fallback_vertices, 0, "{name}");
    }
}

#[test]
fn torus_splits_exactly_its_mirror_seam() {
    let (major, minor) = (48, 24);
    let mesh = generate::mirrored_torus(major, minor);
    let out = tbn::Algorithm::Lengyel.compute_cpu(&mesh, "torus").unwrap();
    // The u = 1 column is shared by a +1 and a -1 quad column; the u = 0 seam is already
    // duplicated in the mesh, so only the middle column splits.
    assert_eq!(out.stats.split_vertices, (minor + 1) as usize);
    assert_eq!(out.stats.mirrored_faces, (major * minor) as usize);
    // The tangent follows +u: on the +1 half it points along the ring, on the mirrored half
    // against it, so t x b keeps pointing out of the surface in both halves.
    assert_invariants(&mesh, &out);
}

#[test]
fn determinism_across_thread_counts() {
    // Sizes below, around and above the point where steps stop running on the calling thread
    // (MikkTSpace runs the first two whole on the calling thread, the third across the pool),
    // indexed and with every corner its own vertex (the weld runs its one-thread table on one
    // thread and its partitions on more).
    // The zeroed grids have zero normals here and there, repaired beside the weld (indexed)
    // and on the compact path (unindexed). The largest grid followed by copies of its
    // vertices looks distinct in the weld's sample (the weld then runs beside the steps of a
    // mesh with nothing to weld), but welds.
    for cells in [20, 50, 300] {
        let grid = generate::grid(cells, 3.0, true).with_smooth_normals();
        let mut zeroed = grid.clone();
        for normal in zeroed.normals.as_mut().unwrap().iter_mut().step_by(97) {
            *normal = [0.0; 3];
        }
        for (mesh, algorithm) in [
            (&grid, tbn::Algorithm::Lengyel),
            (&grid, tbn::Algorithm::Mikktspace),
            (&common::unindexed(&grid), tbn::Algorithm::Mikktspace),
            (&zeroed, tbn::Algorithm::Mikktspace),
            (&common::unindexed(&zeroed), tbn::Algorithm::Mikktspace),
            (&with_copies_after(&grid), tbn::Algorithm::Mikktspace),
        ] {
            let run = |threads| {
                rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .unwrap()
                    .install(|| algorithm.compute_cpu(mesh, "grid").unwrap())
            };
            let one = run(1);
            for threads in [2, 3, 8] {
                let other = run(threads);
                let case = format!(
                    "{algorithm:?}, {cells} cells, {} vertices, {threads} threads",
                    mesh.vertex_count()
                );
                assert_eq!(bits(&one), bits(&other), "{case}");
                assert_eq!(one.indices, other.indices, "{case}");
            }
        }
    }
}

/// `mesh` twice, the second time over copies of its vertices numbered after them.
fn with_copies_after(mesh: &Mesh) -> Mesh {
    let n = mesh.vertex_count() as u32;
    let twice = |values: &[[f32; 3]]| [values, values].concat();
    Mesh {
        positions: twice(&mesh.positions),
        normals: mesh.normals.as_deref().map(twice),
        uvs: [&mesh.uvs[..], &mesh.uvs[..]].concat(),
        indices: mesh
            .indices
            .iter()
            .copied()
            .chain(mesh.indices.iter().map(|&v| v + n))
            .collect(),
    }
}

fn bits(t: &Tangents) -> Vec<[u32; 4]> {
    t.tangents.iter().map(|v| v.map(f32::to_bits)).collect()
}

#[test]
fn validation_names_the_problem() {
    let good = quad([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]);
    let mut m = good.clone();
    m.indices.push(0);
    assert_eq!(m.validate(), Err(MeshProblem::IndexCountNotMultipleOf3(7)));
    let mut m = good.clone();
    m.indices[4] = 9;
    assert_eq!(
        m.validate(),
        Err(MeshProblem::IndexOutOfRange {
            position: 4,
            value: 9,
            vertex_count: 4
        })
    );
    let mut m = good.clone();
    m.positions[2][1] = f32::NAN;
    assert!(matches!(
        m.validate(),
        Err(MeshProblem::NonFinite {
            attribute: "POSITION",
            vertex: 2,
            ..
        })
    ));
    let mut m = good.clone();
    m.uvs.pop();
    assert!(matches!(
        m.validate(),
        Err(MeshProblem::CountMismatch { .. })
    ));
    let mut m = good;
    m.indices.clear();
    let error = tbn::Algorithm::Lengyel
        .compute_cpu(&m, "empty.obj")
        .unwrap_err()
        .to_string();
    assert_eq!(error, "empty.obj: the mesh has no triangles");
}

#[test]
fn zero_normals_are_replaced_by_smooth_ones() {
    let mut mesh = quad([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]);
    mesh.normals.as_mut().unwrap()[1] = [0.0, 0.0, 0.0];
    assert_eq!(normals::unit_normals(&mesh)[1], [0.0, 0.0, 1.0]);
    let out = tbn::Algorithm::Lengyel.compute_cpu(&mesh, "quad").unwrap();
    assert_invariants(&mesh, &out);
}

/// Copies of a vertex (an unindexed file) that all have a zero normal: each copy's normal is
/// repaired over its own faces and written so, so its tangent must be orthogonal to that one,
/// not to another copy's.
#[test]
fn copies_with_zero_normals_are_orthogonal_to_their_own_repaired_normal() {
    let mut torus = generate::mirrored_torus(16, 8).with_smooth_normals();
    for normal in torus.normals.as_mut().unwrap().iter_mut().step_by(5) {
        *normal = [0.0; 3];
    }
    // Indexed, unindexed, and unindexed with the faces reversed (corner order not vertex order).
    let unindexed = common::unindexed(&torus);
    let mut reversed = unindexed.clone();
    reversed.indices.reverse();
    for mesh in [&torus, &unindexed, &reversed] {
        for algorithm in [tbn::Algorithm::Mikktspace, tbn::Algorithm::Lengyel] {
            let out = algorithm.compute_cpu(mesh, "torus").unwrap();
            assert_invariants(mesh, &out);
        }
    }
}

#[test]
fn huge_coordinates_with_small_triangles_stay_finite() {
    let mut mesh = generate::grid(10, 1.0, false);
    for p in &mut mesh.positions {
        p[0] = 1.0e7 + p[0] * 0.01;
        p[1] = 1.0e7 + p[1] * 0.01;
    }
    let out = tbn::Algorithm::Lengyel.compute_cpu(&mesh, "far").unwrap();
    assert_invariants(&mesh, &out);
}

/// The corpus cubes: on faces with proper UVs every vertex belongs to one planar face, where the
/// Lengyel and MikkTSpace tangents coincide, so the stored MikkTSpace answers apply.
#[test]
fn corpus_cube_obj_matches_its_expected_tangents() {
    let root = common::corpus();
    let scene = tbn_formats::load(
        &root.join("obj/mikktspace-crate-cube/cube.obj"),
        &Default::default(),
    )
    .unwrap();
    let expected: serde_json::Value = serde_json::from_slice(
        &std::fs::read(root.join("obj/mikktspace-crate-cube/expected_tangents.json")).unwrap(),
    )
    .unwrap();
    let primitive = &scene.primitives[0];
    let out = tbn::Algorithm::Lengyel
        .compute_cpu(&primitive.mesh, &primitive.label)
        .unwrap();
    let mut checked = 0;
    for result in expected["results"].as_array().unwrap() {
        let face = result["face"].as_u64().unwrap() as usize;
        let corner = result["vert"].as_u64().unwrap() as usize;
        let t: Vec<f32> = result["tangent"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap() as f32)
            .collect();
        let w = if result["bitangent_preserves_orientation"].as_bool().unwrap() {
            1.0
        } else {
            -1.0
        };
        let mesh = &primitive.mesh;
        let tri: Vec<usize> = (0..3)
            .map(|k| mesh.indices[face * 3 + k] as usize)
            .collect();
        let degenerate = tri.iter().all(|&v| mesh.uvs[v][0] == mesh.uvs[tri[0]][0]);
        if degenerate {
            continue;
        }
        let ours = out.tangents[out.indices[face * 3 + corner] as usize];
        assert!(
            common::angle_degrees(ours, [t[0], t[1], t[2], w]) < 0.01,
            "face {face} corner {corner}: {ours:?} vs {t:?}"
        );
        assert_eq!(ours[3], w, "face {face} corner {corner}");
        checked += 1;
    }
    assert_eq!(checked, 48, "the four faces with proper UVs");
}

#[test]
fn corpus_cube_glb_matches_its_expected_tangents_with_the_gltf_w_flip() {
    let root = common::corpus();
    let scene = tbn_formats::load(
        &root.join("mikktspace-wasm-cube/cube.glb"),
        &Default::default(),
    )
    .unwrap();
    let expected: serde_json::Value = serde_json::from_slice(
        &std::fs::read(root.join("mikktspace-wasm-cube/expected_tangents.json")).unwrap(),
    )
    .unwrap();
    let values: Vec<f32> = expected["tangents"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap() as f32)
        .collect();
    let primitive = &scene.primitives[0];
    let mesh = &primitive.mesh;
    let out = tbn::Algorithm::Lengyel
        .compute_cpu(mesh, &primitive.label)
        .unwrap();
    let mut checked = 0;
    for (corner, e) in values.chunks_exact(4).enumerate() {
        let face = corner / 3;
        let tri: Vec<usize> = (0..3)
            .map(|k| mesh.indices[face * 3 + k] as usize)
            .collect();
        if tri.iter().all(|&v| mesh.uvs[v][0] == mesh.uvs[tri[0]][0]) {
            continue;
        }
        let ours = out.tangents[out.indices[corner] as usize];
        // Raw MikkTSpace on glTF's stored (v-down) UVs: same xyz, opposite w.
        assert!(
            common::angle_degrees(ours, [e[0], e[1], e[2], 0.0]) < 0.01,
            "corner {corner}: {ours:?} vs {e:?}"
        );
        assert_eq!(ours[3], -e[3], "corner {corner}");
        checked += 1;
    }
    assert_eq!(checked, 48);
}

#[test]
fn corpus_mirror_test_agrees_with_blender_on_w_at_every_corner() {
    let root = common::corpus();
    let path = root.join("NormalTangentMirrorTest/NormalTangentMirrorTest.glb");
    let (document, buffers, _) = gltf::import(&path).unwrap();
    let scene = tbn_formats::load(&path, &Default::default()).unwrap();
    let gltf_primitive = document
        .meshes()
        .next()
        .unwrap()
        .primitives()
        .next()
        .unwrap();
    let reader = gltf_primitive.reader(|b| Some(&buffers[b.index()]));
    let stored: Vec<[f32; 4]> = reader.read_tangents().unwrap().collect();
    let indices: Vec<u32> = reader.read_indices().unwrap().into_u32().collect();
    let primitive = &scene.primitives[0];
    let out = tbn::Algorithm::Lengyel
        .compute_cpu(&primitive.mesh, &primitive.label)
        .unwrap();
    assert_eq!(indices.len(), out.indices.len());
    let mismatches = indices
        .iter()
        .zip(&out.indices)
        .filter(|(&a, &b)| stored[a as usize][3] != out.tangents[b as usize][3])
        .count();
    assert_eq!(
        mismatches, 0,
        "w differs from Blender's on {mismatches} corners"
    );
    assert!(
        stored.iter().any(|t| t[3] < 0.0),
        "the file has mirrored corners to check"
    );
}

/// Found by the mesh_reference fuzzer: faces around 1e-21 in size give tangent sums near 1e-21,
/// whose squared length is a denormal; normalising those directly gave lengths of 1.011.
#[test]
fn tiny_faces_and_tiny_normals_still_give_unit_vectors() {
    let mut mesh = generate::mirrored_torus(12, 8);
    for p in &mut mesh.positions {
        *p = p.map(|c| c * 1e-21);
    }
    for n in mesh.normals.as_mut().unwrap() {
        *n = n.map(|c| c * 1e-30);
    }
    let out = tbn::Algorithm::Lengyel.compute_cpu(&mesh, "tiny").unwrap();
    assert_eq!(out.stats.fallback_vertices, 0);
    assert_invariants(&mesh, &out);
}

/// Found by the mesh_reference fuzzer: finite positions near f32::MAX whose differences overflow
/// made the smooth-normal fallback sum NaN, and the NaN slipped through to the tangent.
#[test]
fn overflowing_coordinates_never_give_nan() {
    let mesh = Mesh {
        positions: vec![
            [3e38, 0.0, 0.0],
            [-3e38, 1.0, 0.0],
            [0.0, -3e38, 3e38],
            [1.0, 1.0, 1.0],
        ],
        uvs: vec![[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0]],
        normals: Some(vec![[0.0; 3]; 4]),
        indices: vec![0, 1, 2, 1, 3, 2, 0, 2, 3],
    };
    let out = tbn::Algorithm::Lengyel.compute_cpu(&mesh, "huge").unwrap();
    assert_invariants(&mesh, &out);
}

/// The three corners of every triangle share w, degenerate ones included (a pole's triangles
/// of a UV sphere, whose apex vertex no other face uses): a degenerate face takes the w of the
/// first ordinary face found at its corners, as meshoptimizer's output has it there.
#[test]
fn the_corners_of_every_triangle_share_w_degenerate_ones_included() {
    for (segments, rings) in [(16, 32), (32, 16), (7, 5)] {
        let mesh = common::pole_row_sphere(segments, rings);
        let normals = tbn::normals::unit_normals(&mesh);
        let meshopt = common::meshopt_tangents(&mesh, &normals, true);
        for algorithm in tbn::Algorithm::ALL {
            let out = algorithm.compute_cpu(&mesh, "sphere").unwrap();
            for (f, face) in out.indices.chunks_exact(3).enumerate() {
                let w = [0, 1, 2].map(|k| out.tangents[face[k] as usize][3]);
                assert!(
                    w[0] == w[1] && w[1] == w[2],
                    "{} {segments}x{rings} face {f}: {w:?}",
                    algorithm.name()
                );
                let view = tbn::MeshView::from(&mesh);
                let info = tbn::mikktspace::face_info(view.positions, view.uvs, view.indices, f);
                if algorithm == tbn::Algorithm::Mikktspace
                    && info.flags & tbn::mikktspace::DEGENERATE != 0
                {
                    assert_eq!(
                        w[0],
                        meshopt[3 * f][3],
                        "{segments}x{rings} degenerate face {f}"
                    );
                }
            }
        }
    }
}
