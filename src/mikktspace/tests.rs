//! Unit tests of the steps against each other and the scalar paths.

use super::faces::*;
use super::frames::*;
use super::groups::*;
use super::weld::*;
use super::*;
use crate::view::{Strided, Uvs};
use crate::Mesh;
use glam::Vec3;

/// A xorshift64 sequence from `state` (not zero): reproducible pseudo-random test inputs.
fn xorshift(mut state: u64) -> impl FnMut() -> u64 {
    move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    }
}

/// A mesh's adjacency, unit normals and steps 2 and 4 one face at a time (nothing welded):
/// what the step tests build their [`Topology`] from.
struct Steps {
    adjacency: Adjacency,
    normals: Vec<[f32; 3]>,
    infos: Vec<FaceInfo>,
    preserving: Vec<bool>,
}

impl Steps {
    fn of(mesh: &Mesh) -> Self {
        let view = MeshView::from(mesh);
        let adjacency = Adjacency::build(&mesh.indices, mesh.vertex_count());
        let normals = unit_normals_over(mesh, &adjacency);
        let infos: Vec<FaceInfo> = (0..mesh.triangle_count())
            .map(|f| face_info(view.positions, view.uvs, view.indices, f))
            .collect();
        let preserving = (0..mesh.triangle_count())
            .map(|f| face_orientation(&mesh.indices, &infos, &adjacency, f))
            .collect();
        Steps {
            adjacency,
            normals,
            infos,
            preserving,
        }
    }

    fn topology<'a>(&'a self, mesh: &'a Mesh) -> Topology<'a> {
        Topology {
            normals: &self.normals,
            corners: &mesh.indices,
            adjacency: &self.adjacency,
            infos: &self.infos,
            preserving: &self.preserving,
            mesh: MeshView::from(mesh),
        }
    }
}

/// Meshes whose faces take every branch of steps 2 and 5: degenerate and flat-UV faces,
/// magnitudes around the smallest normal `f32`, overflowing bitangents.
fn every_branch() -> Vec<Mesh> {
    let scaled = |mut mesh: Mesh, factor: f32| {
        mesh.positions
            .iter_mut()
            .flatten()
            .for_each(|x| *x *= factor);
        mesh
    };
    let mut degenerate = crate::generate::mirrored_torus(12, 6);
    // Collapse some faces (two corners at one position) and flatten some UVs.
    for f in (0..degenerate.triangle_count()).step_by(5) {
        let [a, b] = [0, 1].map(|k| degenerate.indices[f * 3 + k] as usize);
        degenerate.positions[b] = degenerate.positions[a];
    }
    for uv in degenerate.uvs.iter_mut().step_by(7) {
        *uv = [0.25, 0.25];
    }
    let mut stretched_u = scaled(crate::generate::grid(7, 1.0, false), 3e37);
    stretched_u.uvs.iter_mut().for_each(|uv| uv[0] *= 1e3);
    vec![
        crate::generate::mirrored_torus(16, 8),
        crate::generate::uv_sphere(12, 7),
        crate::generate::grid(9, 4.0, false).with_smooth_normals(),
        scaled(crate::generate::uv_sphere(9, 5), 1e-20),
        scaled(
            crate::generate::grid(7, 1.0, true).with_smooth_normals(),
            1e18,
        ),
        // |os| / |area| about the smallest normal f32, and below it (subnormal positions).
        scaled(crate::generate::uv_sphere(9, 5), 1e-37),
        scaled(crate::generate::uv_sphere(9, 5), 1e-40),
        // Huge positions and u: ot overflows while os stays finite.
        stretched_u,
        degenerate,
    ]
}

#[test]
fn batched_face_infos_have_the_scalar_bits() {
    // Each kind of lanes this CPU has: `lanes` names it in a failure.
    crate::lanes::with_each_kind(|lanes| {
        let mut seen = [false; 4];
        for mesh in every_branch() {
            let view = MeshView::from(&mesh);
            let faces = mesh.triangle_count();
            let scalar: Vec<FaceInfo> = (0..faces)
                .map(|f| face_info(view.positions, view.uvs, view.indices, f))
                .collect();
            // Ranges starting anywhere, with and without a partial block at the end.
            for first in [0, 3, 8] {
                let mut batched = vec![<FaceInfo as bytemuck::Zeroable>::zeroed(); faces - first];
                face_infos(view.positions, view.uvs, view.indices, first, &mut batched);
                for (k, (a, b)) in scalar[first..].iter().zip(&batched).enumerate() {
                    let bits = |i: &FaceInfo| -> [u32; 7] { bytemuck::cast(*i) };
                    assert_eq!(
                        bits(a),
                        bits(b),
                        "{lanes}: face {}: {a:?} vs {b:?}",
                        first + k
                    );
                }
            }
            for info in &scalar {
                let flat = info.flags & GROUP_WITH_ANY != 0 && info.flags & DEGENERATE == 0;
                let own = info.flags & GROUP_WITH_ANY == 0;
                let kinds = [
                    info.flags & DEGENERATE != 0,
                    flat,
                    own,
                    own && info.flags & PRESERVING == 0,
                ];
                for (seen, kind) in seen.iter_mut().zip(kinds) {
                    *seen |= kind;
                }
            }
        }
        // Degenerate, group-with-any, ordinary and mirrored faces all took part.
        assert_eq!(seen, [true; 4]);
    });
}

#[test]
fn batched_slot_vectors_have_the_scalar_bits() {
    // Each kind of lanes this CPU has: `lanes` names it in a failure.
    crate::lanes::with_each_kind(|lanes| {
        for mesh in every_branch() {
            let view = MeshView::from(&mesh);
            let steps = Steps::of(&mesh);
            let topology = steps.topology(&mesh);
            let (mut scalar, mut batched, mut faces) = (Vec::new(), Vec::new(), Vec::new());
            for vertex in 0..mesh.vertex_count() {
                slot_vectors(view.positions, view.indices, &topology, vertex, &mut scalar);
            }
            // Ranges that start and end inside a lane group, of changing lengths (so a range's
            // last block keeps lanes of the block before).
            let (mut start, mut lengths) = (0, [40, 13, 5].into_iter().cycle());
            while start < mesh.vertex_count() {
                let end = (start + lengths.next().unwrap()).min(mesh.vertex_count());
                slot_vectors_batch(
                    view.positions,
                    view.indices,
                    &topology,
                    start..end,
                    &mut batched,
                    &mut faces,
                );
                start = end;
            }
            let one_by_one: Vec<SlotFace> = (0..mesh.vertex_count())
                .flat_map(|v| topology.adjacency.corners_of(v))
                .map(|&c| SlotFace::of(&mesh.indices, topology.infos, topology.preserving, c))
                .collect();
            assert_eq!(faces, one_by_one);
            let bits = |v: &SlotVectors| {
                let [t, b] = [v.tangent, v.bitangent].map(|x| x.to_array().map(f32::to_bits));
                (t, b, v.contribution.to_array().map(f32::to_bits))
            };
            assert_eq!(scalar.len(), batched.len());
            for (slot, (a, b)) in scalar.iter().zip(&batched).enumerate() {
                assert_eq!(bits(a), bits(b), "{lanes}: slot {slot}: {a:?} vs {b:?}");
            }
        }
    });
}

#[test]
fn batched_one_group_frames_have_the_scalar_bits() {
    // Each kind of lanes this CPU has: `lanes` names it in a failure.
    crate::lanes::with_each_kind(|lanes| {
        let mut bits = xorshift(0x9e37_79b9_7f4a_7c15);
        let mut random = move || (bits() >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0;
        let normals: Vec<[f32; 3]> = (0..203)
            .map(|k| {
                let n = Vec3::new(random(), random(), random()).normalize_or(Vec3::Z);
                if k % 17 == 0 {
                    [0.0, 0.0, 1.0]
                } else {
                    n.to_array()
                }
            })
            .collect();
        let groups: Vec<(usize, OneGroup)> = (0..normals.len())
            .map(|v| {
                let n = Vec3::from(normals[v]);
                let t = Vec3::new(random(), random(), random());
                // Ordinary sums, cancelled ones, ones along the normal, zero, huge and non-finite.
                let (t, w) = match v % 7 {
                    0 => (t * 1e-9, 1.0),
                    1 => (n * 3.0, 2.0),
                    2 => (Vec3::ZERO, 0.0),
                    3 => (t * 3e38, 5.0),
                    4 => (Vec3::new(f32::NAN, 1.0, 0.0), 1.0),
                    _ => (t, random().abs() * 6.0),
                };
                let word = v as u32 | if v % 2 == 0 { W_NEGATIVE } else { 0 };
                (
                    v,
                    OneGroup {
                        sum: t.extend(w),
                        word,
                    },
                )
            })
            .collect();
        let mut batched = Vec::new();
        one_group_frames(&normals, &groups, &mut batched);
        assert_eq!(batched.len(), groups.len());
        let mut fallbacks = 0;
        for (&(v, group), &(u, frame)) in groups.iter().zip(&batched) {
            let scalar = group.frame(normals[v]);
            let bits = |f: CornerFrame| -> [u32; 4] { bytemuck::cast(f) };
            assert_eq!((v, bits(scalar)), (u, bits(frame)), "{lanes}: {group:?}");
            fallbacks += usize::from(frame.group & FALLBACK != 0);
        }
        assert!(fallbacks > 0 && fallbacks < groups.len());
    });
}

/// A mirrored torus with every seventh face collapsed (two corners at one position).
fn collapsed_torus() -> Mesh {
    let mut mesh = crate::generate::mirrored_torus(24, 12);
    for f in (0..mesh.triangle_count()).step_by(7) {
        let [a, b] = [0, 1].map(|k| mesh.indices[f * 3 + k] as usize);
        mesh.positions[b] = mesh.positions[a];
    }
    mesh
}

#[test]
fn the_one_simple_group_shortcut_gives_the_general_frames() {
    let degenerate = collapsed_torus();
    for (mesh, mostly_simple) in [
        (crate::generate::mirrored_torus(32, 16), true),
        (crate::generate::uv_sphere(24, 12), true),
        (
            crate::generate::grid(20, 30.0, false).with_smooth_normals(),
            true,
        ),
        (
            crate::generate::grid(21, 1.0, true).with_smooth_normals(),
            true,
        ),
        (degenerate, false),
    ] {
        let view = MeshView::from(&mesh);
        let steps = Steps::of(&mesh);
        let topology = steps.topology(&mesh);
        let mut work = GroupScratch::default();
        let (mut vectors, mut with, mut without) = (Vec::new(), Vec::new(), Vec::new());
        let mut simple_vertices = 0;
        for vertex in 0..mesh.vertex_count() {
            vectors.clear();
            slot_vectors(
                view.positions,
                view.indices,
                &topology,
                vertex,
                &mut vectors,
            );
            let empty = <CornerFrame as bytemuck::Zeroable>::zeroed();
            with.clear();
            with.resize(vectors.len(), empty);
            without.clear();
            without.resize(vectors.len(), empty);
            vertex_groups(&topology, vertex, &vectors, &mut work, &mut with);
            let faces: Vec<SlotFace> = topology
                .adjacency
                .corners_of(vertex)
                .iter()
                .map(|&c| SlotFace::of(&mesh.indices, topology.infos, topology.preserving, c))
                .collect();
            let general = groups_of(
                &topology,
                vertex,
                &vectors,
                &faces,
                &mut work,
                &mut without,
                false,
            );
            assert!(general.is_none(), "the general path writes every frame");
            let bits = |f: &[CornerFrame]| -> Vec<[u32; 4]> {
                f.iter().map(|f| bytemuck::cast(*f)).collect()
            };
            assert_eq!(bits(&with), bits(&without), "vertex {vertex}");
            let first = without.first().map(|f| f.group);
            simple_vertices += usize::from(without.iter().all(|f| Some(f.group) == first));
        }
        // Most vertices of a smooth mesh have one simple group: the shortcut is what runs.
        let share = simple_vertices as f64 / mesh.vertex_count() as f64;
        assert!(share > 0.5 || !mostly_simple, "{share}");
    }
}

#[test]
fn neighbours_from_the_vertex_rows_are_those_of_each_face() {
    let degenerate = collapsed_torus();
    // Non-manifold edges (three and four faces on one edge, both windings) and a fan of
    // 80 faces round vertex 0, whose row takes the long-row path.
    let mut tangled = crate::generate::grid(12, 1.0, false);
    let copies: Vec<u32> = tangled.indices[..60].to_vec();
    tangled.indices.extend(&copies);
    tangled
        .indices
        .extend(copies.chunks(3).flat_map(|t| [t[0], t[2], t[1]]));
    for k in 1..=80u32 {
        tangled.indices.extend([0, k % 100 + 1, (k + 1) % 100 + 1]);
    }
    for mesh in [
        crate::generate::mirrored_torus(32, 16),
        crate::generate::grid(20, 30.0, false),
        degenerate,
        tangled,
    ] {
        let view = MeshView::from(&mesh);
        let adjacency = Adjacency::build(&mesh.indices, mesh.vertex_count());
        let infos: Vec<FaceInfo> = (0..mesh.triangle_count())
            .map(|f| face_info(view.positions, view.uvs, view.indices, f))
            .collect();
        let one_by_one: Vec<[u32; 3]> = (0..mesh.triangle_count())
            .map(|f| face_neighbors(&mesh.indices, &infos, &adjacency, f))
            .collect();
        // Each slot's link, as the face it names, is that face's neighbour across the edge
        // leaving the vertex.
        let mut from_rows = vec![[NO_NEIGHBOR; 3]; mesh.triangle_count()];
        let mut links = Vec::new();
        let preserving = vec![true; mesh.triangle_count()];
        for vertex in 0..mesh.vertex_count() {
            let slots: Vec<SlotFace> = adjacency
                .corners_of(vertex)
                .iter()
                .map(|&c| SlotFace::of(&mesh.indices, &infos, &preserving, c))
                .collect();
            row_links(
                &mesh.indices,
                &infos,
                &adjacency,
                vertex,
                &slots,
                &mut links,
            );
            let row = adjacency.corners_of(vertex);
            assert_eq!(links.len(), row.len());
            for (&c, &t) in row.iter().zip(&links) {
                if t != NO_NEIGHBOR {
                    from_rows[c as usize / 3][c as usize % 3] = row[t as usize] / 3;
                }
            }
        }
        assert_eq!(from_rows, one_by_one);
        assert!(from_rows.iter().flatten().any(|&n| n != NO_NEIGHBOR));
    }
}

#[test]
fn each_vertex_gets_the_lowest_vertex_of_its_hash() {
    let mut random = xorshift(0x2545_f491_4f6c_dd1d);
    for n in [0, 1, 2, 7, 100, 5000, 70_000] {
        // Spread hashes, hashes sharing their top bits, repeated hashes, and hashes of one
        // partition that differ only in bits above a table's slot bits.
        for shape in 0..4 {
            let hashes: Vec<u32> = (0..n)
                .map(|_| {
                    let h = (random() >> 32) as u32;
                    match shape {
                        0 => h,
                        1 => h >> 20,
                        2 => (h % 5) << 8 | (h % 3) << 28,
                        _ => 0xAB00_0000 | (h & 0xFF) << 16,
                    }
                })
                .collect();
            let mut first_of = std::collections::HashMap::new();
            let expected: Vec<u32> = (0..n as u32)
                .map(|v| *first_of.entry(hashes[v as usize]).or_insert(v))
                .collect();
            assert_eq!(
                lowest_of_each_hash(n, |v| hashes[v]),
                expected,
                "{n} items, shape {shape}"
            );
        }
    }
}

#[test]
fn weld_names_the_lowest_identical_vertex() {
    let positions = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [-0.0, 0.0, 0.0]];
    let normals = [[0.0, 0.0, 1.0]; 3];
    let uvs = [[0.0, 0.0], [1.0, 0.0], [0.0, -0.0]];
    let (positions, uvs) = (Strided::from_slice(&positions), Strided::from_slice(&uvs));
    let weld = weld(positions, &normals[..], Uvs::v_up(uvs));
    assert_eq!(weld.welded(), vec![0, 1, 0]);
    assert!(!weld.same_bits, "vertex 2's -0.0 bits are not vertex 0's");
}

#[test]
fn weld_compares_input_normal_bits_and_repaired_unit_normals() {
    let positions = [[0.0, 0.0, 0.0]; 4];
    // One bit apart (they normalise to one vector), identical, and a zero normal repaired.
    let input = [
        [0.0, 0.0, 1.0],
        [0.0, 0.0, 0.99999994],
        [0.0, 0.0, 1.0],
        [0.0; 3],
    ];
    let unit = [[0.0, 0.0, 1.0]; 4];
    let uvs = [[0.0, 0.0]; 4];
    let normals = WeldNormals {
        input: Some(Strided::from_slice(&input)),
        unit: &unit,
    };
    let (positions, uvs) = (Strided::from_slice(&positions), Strided::from_slice(&uvs));
    // The repaired normal is (0, 0, 1) too, but the zero input keeps the last vertex apart.
    let weld = weld(positions, normals, Uvs::v_up(uvs));
    assert_eq!(weld.welded(), vec![0, 1, 0, 3]);
    assert!(weld.same_bits);
}

/// Every corner its own vertex (what an unindexed file gives): the copies weld back together.
fn unindexed(mesh: &Mesh) -> Mesh {
    let pick = |c: &u32| *c as usize;
    Mesh {
        positions: mesh
            .indices
            .iter()
            .map(|c| mesh.positions[pick(c)])
            .collect(),
        uvs: mesh.indices.iter().map(|c| mesh.uvs[pick(c)]).collect(),
        normals: mesh
            .normals
            .as_ref()
            .map(|n| mesh.indices.iter().map(|c| n[pick(c)]).collect()),
        indices: (0..mesh.indices.len() as u32).collect(),
    }
}

/// Steps 2-6 on the welded rows (no compact mesh), as the GPU passes run them.
fn on_welded_rows(mesh: &Mesh) -> Tangents {
    let normals = crate::normals::input_normals(mesh).into_owned();
    let mesh = Mesh {
        normals: Some(normals),
        ..mesh.clone()
    };
    let view = MeshView::from(&mesh);
    let vertex_adjacency = Adjacency::build(view.indices, view.vertex_count());
    let unit = unit_normals_over(view, &vertex_adjacency);
    let weld_normals = WeldNormals {
        input: view.normals,
        unit: &unit,
    };
    let welded = weld(view.positions, weld_normals, view.uvs).welded();
    steps_2_to_6(
        &view,
        view.positions,
        &unit,
        &vertex_adjacency,
        &welded,
        infos_of(view.indices, view.positions, view.uvs),
    )
}

#[test]
fn the_compact_mesh_gives_the_bits_of_the_welded_rows() {
    let mut meshes: Vec<Mesh> = every_branch().iter().map(unindexed).collect();
    // Partly welded: half the vertices copied, the copies' corners moved onto them.
    let mut partly = crate::generate::grid(12, 3.0, true).with_smooth_normals();
    let count = partly.positions.len() as u32;
    for c in (0..partly.indices.len()).step_by(2) {
        let v = partly.indices[c] as usize;
        partly.positions.push(partly.positions[v]);
        partly.uvs.push(partly.uvs[v]);
        let normals = partly.normals.as_mut().unwrap();
        normals.push(normals[v]);
        partly.indices[c] = count + c as u32 / 2;
    }
    // The same with its faces in reverse order, so that corner order is not vertex order.
    let mut reversed = partly.clone();
    reversed.indices = partly.indices.chunks(3).rev().flatten().copied().collect();
    meshes.push(partly);
    meshes.push(reversed);
    // A copy whose position differs from its representative's in the sign of a zero: the weld
    // takes them as one, the compact mesh cannot, and the welded rows are kept.
    let mut signed_zero = unindexed(&crate::generate::grid(4, 0.0, false));
    let zero = signed_zero
        .positions
        .iter()
        .position(|p| p[0] == 0.0)
        .unwrap();
    let mut copy = signed_zero.positions[zero];
    copy[0] = -0.0;
    let twin = (0..signed_zero.positions.len())
        .find(|&v| {
            v != zero
                && signed_zero.positions[v] == signed_zero.positions[zero]
                && signed_zero.uvs[v] == signed_zero.uvs[zero]
        })
        .unwrap();
    signed_zero.positions[twin] = copy;
    meshes.push(signed_zero);
    // A vertex whose copies all have a zero normal (each repaired over its own faces),
    // and vertices in no face, with a normal of any length and with none usable.
    let mut repaired = crate::generate::mirrored_torus(8, 4).with_smooth_normals();
    repaired.normals.as_mut().unwrap()[5] = [0.0; 3];
    let mut repaired = unindexed(&repaired);
    for normal in [[0.0, 3.0, 0.0], [0.0; 3]] {
        repaired.positions.push([9.0, 9.0, 9.0]);
        repaired.uvs.push([0.5, 0.5]);
        repaired.normals.as_mut().unwrap().push(normal);
    }
    meshes.push(repaired);
    for (m, mesh) in meshes.iter().enumerate() {
        let compact = compute(mesh, "compact").unwrap();
        let rows = on_welded_rows(mesh);
        let bits = |t: &Tangents| {
            t.tangents
                .iter()
                .map(|v| v.map(f32::to_bits))
                .collect::<Vec<_>>()
        };
        assert_eq!(compact.indices, rows.indices, "mesh {m}");
        assert_eq!(compact.source, rows.source, "mesh {m}");
        assert_eq!(bits(&compact), bits(&rows), "mesh {m}");
        assert_eq!(compact.fallback, rows.fallback, "mesh {m}");
        assert_eq!(compact.stats, rows.stats, "mesh {m}");
    }
}
