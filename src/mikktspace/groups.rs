//! Step 5: the groups of faces around each welded vertex and their tangents.

use super::faces::{row_links, signed_face_vectors, FaceInfo, SlotFace};
#[cfg(test)]
use super::frames::{corner_contribution, steady_direction};
use super::frames::{
    exact_projection, final_tangent, opposite, CornerFrame, ARC_COSINE_COEFFICIENTS, CANCELLED,
    STEADY,
};
use super::weld::WeldNormals;
use super::{DEGENERATE, FALLBACK, GROUP_ID, GROUP_WITH_ANY, NO_NEIGHBOR, W_NEGATIVE};
use crate::math::{
    dot, fallback_tangent, max_abs, normalized_lanes, NORMALIZE_MAX, NORMALIZE_MIN, VANISHING,
};
use crate::mesh::Adjacency;
use crate::view::{Attribute, MeshView};
use glam::{Vec3, Vec4};

/// Everything steps 3-5 read.
pub(crate) struct Topology<'a> {
    /// Unit vertex normals.
    pub normals: &'a [[f32; 3]],
    /// Welded vertex of each corner.
    pub corners: &'a [u32],
    /// Adjacency of the welded vertices.
    pub adjacency: &'a Adjacency,
    /// Step 2 per face.
    pub infos: &'a [FaceInfo],
    /// Step 4 per face.
    pub preserving: &'a [bool],
    /// The mesh (its normals given), for the exact vectors of the "opposite" test.
    pub mesh: MeshView<'a>,
}

impl Topology<'_> {
    /// The [`exact_projection`]s of face `face`'s signed tangent and bitangent
    /// ([`signed_face_vectors`]) at welded vertex `vertex`, on the plane of its weld normal
    /// ([`WeldNormals::direction`]: the input normal unless it had to be repaired).
    fn exact_directions(&self, vertex: usize, face: usize) -> [Vec3; 2] {
        let mesh = &self.mesh;
        let weld_normals = WeldNormals {
            input: mesh.normals,
            unit: self.normals,
        };
        let n = Vec3::from(weld_normals.direction(vertex));
        signed_face_vectors(mesh.positions, mesh.uvs, mesh.indices, face)
            .map(|o| exact_projection(n, o))
    }
}

/// What [`vertex_groups`] needs of each slot (corner) of a welded vertex with normal `n`: the
/// face's tangent and bitangent directions on the tangent plane ([`steady_direction`]), and for
/// an ordinary face the [`corner_contribution`] (zero otherwise). See [`slot_vectors`].
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct SlotVectors {
    /// `steady_direction(n, os)`: what the simple-group test reads.
    pub tangent: Vec3,
    /// `steady_direction(n, ot)`.
    pub bitangent: Vec3,
    /// The angle-weighted projected tangent (xyz) and the angle (w).
    pub contribution: Vec4,
}

/// The [`SlotVectors`] of welded vertex `vertex`'s slots, in row order, appended to `out`.
/// A statement of the step for the unit tests, which hold the code that runs to it.
#[cfg(test)]
pub(crate) fn slot_vectors(
    positions: impl Attribute<3>,
    indices: &[u32],
    topology: &Topology,
    vertex: usize,
    out: &mut Vec<SlotVectors>,
) {
    let n = Vec3::from(topology.normals[vertex]);
    for &c in topology.adjacency.corners_of(vertex) {
        let info = &topology.infos[c as usize / 3];
        out.push(SlotVectors {
            tangent: steady_direction(n, Vec3::from(info.os)),
            bitangent: steady_direction(n, Vec3::from(info.ot)),
            contribution: if info.flags & GROUP_WITH_ANY == 0 {
                corner_contribution(positions, indices, info, n, c as usize / 3, c as usize % 3)
            } else {
                Vec4::ZERO
            },
        });
    }
}

/// Lanes of [`slot_vectors_batch`].
const LANES: usize = 8;

/// One block of [`LANES`] slots' inputs, component-major (so that each lane vector is one
/// load): the normal, os, ot, the edges to the previous and next corner, and whether the face
/// is ordinary (1) or groups with any (0).
type Lanes = [[f32; LANES]; 16];

/// [`slot_vectors`] for every welded vertex in `vertices`, appended to `out` in row order,
/// computed eight slots at a time: the same IEEE operations in the same order as the scalar
/// functions, lane by lane, so the same bits (lanes whose scalar code would take another branch
/// are computed anyway and replaced by that branch's value). Each slot's [`SlotFace`] is
/// appended to `faces` on the way.
pub(crate) fn slot_vectors_batch(
    positions: impl Attribute<3>,
    indices: &[u32],
    topology: &Topology,
    vertices: std::ops::Range<usize>,
    out: &mut Vec<SlotVectors>,
    faces: &mut Vec<SlotFace>,
) {
    let adjacency = topology.adjacency;
    let first = adjacency.offsets[vertices.start] as usize;
    let count = adjacency.offsets[vertices.end] as usize - first;
    let base = out.len();
    out.resize(base + count, SlotVectors::default());
    faces.reserve(count);
    let mut blocks = out[base..].chunks_mut(LANES);
    // Lanes past the last slot keep what the block before left there: computed and dropped.
    let mut lanes: Lanes = [[0.0; LANES]; 16];
    let mut filled = 0;
    for vertex in vertices {
        let n = topology.normals[vertex];
        for &c in adjacency.corners_of(vertex) {
            let (face, k) = (c as usize / 3, c as usize % 3);
            let info = &topology.infos[face];
            faces.push(SlotFace::of(
                topology.corners,
                topology.infos,
                topology.preserving,
                c,
            ));
            let corner = &indices[face * 3..face * 3 + 3];
            let position = |j: usize| Vec3::from(positions.at(corner[j] as usize));
            let p1 = position(k);
            let e1 = position((k + 2) % 3) - p1;
            let e2 = position((k + 1) % 3) - p1;
            let ordinary = if info.flags & GROUP_WITH_ANY == 0 {
                1.0
            } else {
                0.0
            };
            let record = [
                n[0], n[1], n[2], info.os[0], info.os[1], info.os[2], info.ot[0], info.ot[1],
                info.ot[2], e1.x, e1.y, e1.z, e2.x, e2.y, e2.z, ordinary,
            ];
            for (component, value) in record.into_iter().enumerate() {
                lanes[component][filled] = value;
            }
            filled += 1;
            if filled == LANES {
                let block = blocks.next().expect("a block per eight slots");
                slot_vectors_of_lanes(&lanes, block);
                filled = 0;
            }
        }
    }
    if let Some(block) = blocks.next() {
        slot_vectors_of_lanes(&lanes, block);
    }
}

/// The [`SlotVectors`] of one block of lanes, for as many slots as `out` holds.
#[inline(always)]
fn slot_vectors_of_lanes(lanes: &Lanes, out: &mut [SlotVectors]) {
    use wide::f32x8;
    type V = [f32x8; 3];
    let dot = |a: &V, b: &V| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    // `v - n (n . v)`; `project`: that normalised as `normalized` does, zero where it vanishes,
    // and `steady_direction`: zero where it is not steady; `unit`: normalised, else left as it is.
    let in_plane = |n: &V, v: &V| -> V {
        let d = dot(n, v);
        [v[0] - n[0] * d, v[1] - n[1] * d, v[2] - n[2] * d]
    };
    let vanishing = f32x8::splat(VANISHING);
    let project = |n: &V, v: &V| -> (V, V) {
        let p = in_plane(n, v);
        let (unit, usable) = normalized_lanes(&p);
        let (pp, vv) = (dot(&p, &p), dot(v, v));
        let kept = usable & pp.simd_gt(vv * vanishing);
        let steady = usable & pp.simd_gt(vv * f32x8::splat(STEADY));
        (
            [0, 1, 2].map(|i| kept.bitselect(unit[i], f32x8::ZERO)),
            [0, 1, 2].map(|i| steady.bitselect(unit[i], f32x8::ZERO)),
        )
    };
    let unit = |p: V| -> V {
        let (unit, usable) = normalized_lanes(&p);
        [0, 1, 2].map(|i| usable.bitselect(unit[i], p[i]))
    };
    const A: [f32; 8] = ARC_COSINE_COEFFICIENTS;
    let lane = |i: usize| f32x8::new(lanes[i]);
    let n = [lane(0), lane(1), lane(2)];
    let (projected, tangent) = project(&n, &[lane(3), lane(4), lane(5)]);
    let (_, bitangent) = project(&n, &[lane(6), lane(7), lane(8)]);
    // corner_contribution: `corner_cosine`, then arc_cosine.
    let (e1, e2) = (
        [lane(9), lane(10), lane(11)],
        [lane(12), lane(13), lane(14)],
    );
    let (p1, p2) = (in_plane(&n, &e1), in_plane(&n, &e2));
    let (p1p1, p2p2) = (dot(&p1, &p1), dot(&p2, &p2));
    let vanished =
        p1p1.simd_le(dot(&e1, &e1) * vanishing) | p2p2.simd_le(dot(&e2, &e2) * vanishing);
    let product = p1p1 * p2p2;
    let short =
        product.simd_ge(f32x8::splat(NORMALIZE_MIN)) & product.simd_le(f32x8::splat(NORMALIZE_MAX));
    let cos = dot(&p1, &p2) * (f32x8::ONE / product.sqrt());
    let cos = if short.all() {
        cos
    } else {
        short.bitselect(cos, dot(&unit(p1), &unit(p2)))
    };
    let cos = vanished.bitselect(f32x8::ZERO, cos);
    let cos = cos
        .is_nan()
        .bitselect(f32x8::ZERO, cos.max(f32x8::splat(-1.0)).min(f32x8::ONE));
    let a = cos.abs();
    let mut p = f32x8::splat(A[7]);
    for k in (0..7).rev() {
        p = p * a + f32x8::splat(A[k]);
    }
    let r = (f32x8::ONE - a).sqrt() * p;
    let angle = cos
        .simd_lt(f32x8::ZERO)
        .bitselect(f32x8::splat(std::f32::consts::PI) - r, r);
    let ordinary = lane(15).simd_gt(f32x8::ZERO);
    let weighted = projected.map(|t| ordinary.bitselect(t * angle, f32x8::ZERO));
    let angle = ordinary.bitselect(angle, f32x8::ZERO);
    let columns = |v: &V| v.map(|x| x.to_array());
    let (t, b, w) = (columns(&tangent), columns(&bitangent), columns(&weighted));
    let angle = angle.to_array();
    for (l, slot) in out.iter_mut().enumerate() {
        *slot = SlotVectors {
            tangent: Vec3::new(t[0][l], t[1][l], t[2][l]),
            bitangent: Vec3::new(b[0][l], b[1][l], b[2][l]),
            contribution: Vec4::new(w[0][l], w[1][l], w[2][l], angle[l]),
        };
    }
}

/// How far inside the half-space of their sum every member of a *simple* group must lie,
/// relative to the sum's largest component (each member's
/// [`steady_direction`](super::frames::steady_direction), so a member whose projection is short
/// is never inside); `SIMPLE_MARGIN` in `shaders/mikk_common.glsl`. Two members that are
/// [`opposite`](super::frames::opposite) have steady directions within about 0.03 degrees
/// (5e-4 radians) of opposite, so `|a + b|` is at most 5e-4 and so is `(a · s + b · s) / |s|`,
/// while each member of a simple group has more than `SIMPLE_MARGIN * max_abs(s)`, at least
/// 5.8e-4 `|s|`: no two members of a simple group are opposite, and its sub-groups are the
/// whole group.
pub(crate) const SIMPLE_MARGIN: f32 = 1e-3;

/// Steady directions with a dot product above this (more than 2.6 degrees from opposite) are
/// not [`opposite`](super::frames::opposite) on any device: opposite exact projections have
/// steady directions within 0.03 degrees (and the rounding's 1e-5 radians) of opposite.
/// `NEAR_OPPOSITE` in `shaders/mikk_common.glsl`.
pub(crate) const NEAR_OPPOSITE: f32 = -0.999;

/// Whether two members' steady directions leave their opposition to the exact test: a
/// direction that is not steady (zero), or a pair at most [`NEAR_OPPOSITE`].
fn undecided(a: &SlotVectors, b: &SlotVectors) -> bool {
    let open = |x: Vec3, y: Vec3| x == Vec3::ZERO || y == Vec3::ZERO || dot(x, y) <= NEAR_OPPOSITE;
    open(a.tangent, b.tangent) || open(a.bitangent, b.bitangent)
}

/// Groups with more members than this skip the sub-group test (it is quadratic) and sum all
/// their members, as a simple group does; `EXACT_LIMIT` in `shaders/mikk_common.glsl`.
pub(crate) const EXACT_LIMIT: usize = 64;

/// Scratch space of [`vertex_groups`], reused from one vertex to the next (no allocation per
/// vertex).
#[derive(Debug, Default)]
pub(crate) struct GroupScratch {
    links: Vec<u32>,
    parent: Vec<u32>,
    roots: Vec<u32>,
    group_sums: Vec<(Vec3, Vec3, Vec4)>,
    members: Vec<usize>,
    head: Vec<u32>,
    next: Vec<u32>,
    simple: Vec<bool>,
    sub_groups: Vec<u64>,
}

/// Step 5 for welded vertex `vertex`: writes the frames of its corners, in adjacency order, to
/// `frames` (one per corner of its row), from its slots' `vectors` ([`slot_vectors`]).
/// A statement of the step for the unit tests, which hold the code that runs to it.
#[cfg(test)]
pub(crate) fn vertex_groups(
    topology: &Topology,
    vertex: usize,
    vectors: &[SlotVectors],
    work: &mut GroupScratch,
    frames: &mut [CornerFrame],
) {
    let faces: Vec<SlotFace> = topology
        .adjacency
        .corners_of(vertex)
        .iter()
        .map(|&c| SlotFace::of(topology.corners, topology.infos, topology.preserving, c))
        .collect();
    if let Some(group) = groups_of(topology, vertex, vectors, &faces, work, frames, true) {
        frames.fill(group.frame(topology.normals[vertex]));
    }
}

/// A vertex whose corners are all one simple group of ordinary faces, as [`groups_of`] finds
/// it: every corner's frame is the one from the group's sum and word.
#[derive(Debug, Clone, Copy)]
pub(super) struct OneGroup {
    /// The group's summed contributions.
    pub(super) sum: Vec4,
    /// The group word: the vertex's first slot and [`W_NEGATIVE`].
    pub(super) word: u32,
}

impl OneGroup {
    /// The frame of every corner of the vertex, whose unit normal is `n`.
    pub(super) fn frame(&self, n: [f32; 3]) -> CornerFrame {
        let n = Vec3::from(n);
        let (t, fallback) = match final_tangent(n, self.sum) {
            Some(t) => (t, 0),
            None => (fallback_tangent(n), FALLBACK),
        };
        CornerFrame {
            t: t.to_array(),
            group: self.word | fallback,
        }
    }
}

/// Whether the slots joined by `links` (each slot's link to the next around the vertex, or
/// [`NO_NEIGHBOR`]) are one group. A slot has at most one link out and one in (only the lowest
/// face with an edge a -> b links, to the one slot whose previous vertex is b), so the group of
/// slot 0 is a chain or a ring: walk it forward, then, for a chain, backward.
fn one_chain(links: &[u32]) -> bool {
    let slots = links.len();
    if slots == 0 {
        return true;
    }
    let (mut reached, mut s) = (1, 0u32);
    loop {
        match links[s as usize] {
            NO_NEIGHBOR => break,
            0 => return reached == slots,
            t => s = t,
        }
        reached += 1;
        if reached > slots {
            return false;
        }
    }
    s = 0;
    while let Some(p) = links.iter().position(|&t| t == s) {
        s = p as u32;
        reached += 1;
        if reached > slots {
            return false;
        }
    }
    reached == slots
}

/// [`OneGroup::frame`] of each `(vertex, group)` in `groups` (vertex normal `normals[vertex]`),
/// eight at a time: the same IEEE operations as [`final_tangent`] lane by lane, the fallback
/// taken where it gives none. Written over the groups' entries as `(vertex, frame)`.
pub(super) fn one_group_frames(
    normals: &[[f32; 3]],
    groups: &[(usize, OneGroup)],
    out: &mut Vec<(usize, CornerFrame)>,
) {
    use wide::f32x8;
    type V = [f32x8; 3];
    const LANES: usize = 8;
    out.clear();
    let mut blocks = groups.chunks_exact(LANES);
    for block in &mut blocks {
        let column = |f: &dyn Fn(&(usize, OneGroup)) -> f32| {
            f32x8::new(std::array::from_fn(|l| f(&block[l])))
        };
        let n: V = [0, 1, 2].map(|i| column(&|g| normals[g.0][i]));
        let t: V = [0, 1, 2].map(|i| column(&|g| g.1.sum[i]));
        let angles = column(&|g| g.1.sum.w);
        let dot = |a: &V, b: &V| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
        let infinity = f32x8::splat(f32::INFINITY);
        let finite = |v: &V| {
            v[0].abs().simd_lt(infinity)
                & v[1].abs().simd_lt(infinity)
                & v[2].abs().simd_lt(infinity)
        };
        let max_abs = |v: &V| v[0].abs().max(v[1].abs()).max(v[2].abs());
        let scale = max_abs(&t);
        let summed = finite(&t)
            & scale.simd_gt(f32x8::ZERO)
            & scale.simd_gt(f32x8::splat(CANCELLED) * angles);
        let s = t.map(|x| x / scale);
        let d = dot(&n, &s);
        let projected: V = [0, 1, 2].map(|i| s[i] - n[i] * d);
        let off_normal = dot(&projected, &projected).simd_gt(dot(&s, &s) * f32x8::splat(VANISHING));
        // `normalized(projected)`.
        let (unit, unit_scaled) = normalized_lanes(&projected);
        let unit = unit.map(|x| x.to_array());
        let found = (summed & off_normal & unit_scaled).to_bitmask();
        for (l, &(vertex, group)) in block.iter().enumerate() {
            let frame = if found >> l & 1 != 0 {
                CornerFrame {
                    t: [unit[0][l], unit[1][l], unit[2][l]],
                    group: group.word,
                }
            } else {
                CornerFrame {
                    t: fallback_tangent(Vec3::from(normals[vertex])).to_array(),
                    group: group.word | FALLBACK,
                }
            };
            out.push((vertex, frame));
        }
    }
    out.extend(
        blocks
            .remainder()
            .iter()
            .map(|&(vertex, group)| (vertex, group.frame(normals[vertex]))),
    );
}

/// [`vertex_groups`]; `shortcut` allows the path for a vertex with one simple group (the tests
/// compare it with the general path), which leaves `frames` to the caller and returns the
/// group (so that a caller with many vertices can finish them together, whose independent
/// divisions then overlap).
pub(super) fn groups_of(
    topology: &Topology,
    vertex: usize,
    vectors: &[SlotVectors],
    faces: &[SlotFace],
    work: &mut GroupScratch,
    frames: &mut [CornerFrame],
    shortcut: bool,
) -> Option<OneGroup> {
    let scratch = vectors;
    let GroupScratch {
        links,
        parent,
        roots,
        group_sums,
        members,
        head,
        next,
        simple,
        sub_groups,
    } = work;
    let Topology {
        normals,
        corners,
        adjacency,
        infos,
        ..
    } = *topology;
    let list = adjacency.corners_of(vertex);
    let first_slot = adjacency.offsets[vertex];
    let n = Vec3::from(normals[vertex]);
    debug_assert_eq!(faces.len(), list.len());
    let degenerate = |s: usize| faces[s].flags & DEGENERATE != 0;
    // Step 3 at this vertex: each slot's neighbour across the edge leaving it, as a slot, kept
    // where the two faces join one group (neither degenerate, equal orientation).
    row_links(corners, infos, adjacency, vertex, faces, links);
    for (s, link) in links.iter_mut().enumerate() {
        let t = *link;
        if t != NO_NEIGHBOR
            && (degenerate(s) || faces[t as usize].preserving != faces[s].preserving)
        {
            *link = NO_NEIGHBOR;
        }
    }
    // The common vertex: every face ordinary, one group, and the group simple. Its frames are
    // those of the general path below (the same sums in the same order, the word of its first
    // slot), found without the group lists.
    if shortcut && faces.iter().all(|f| f.flags & GROUP_WITH_ANY == 0) && one_chain(links) {
        let (mut mt, mut mb, mut sum) = (Vec3::ZERO, Vec3::ZERO, Vec4::ZERO);
        for v in scratch {
            mt += v.tangent;
            mb += v.bitangent;
            sum += v.contribution;
        }
        let simple = list.len() > EXACT_LIMIT
            || scratch.iter().all(|v| {
                dot(v.tangent, mt) > SIMPLE_MARGIN * max_abs(mt)
                    && dot(v.bitangent, mb) > SIMPLE_MARGIN * max_abs(mb)
            });
        if simple {
            let w = match faces.first() {
                Some(f) if !f.preserving => W_NEGATIVE,
                _ => 0,
            };
            return Some(OneGroup {
                sum,
                word: first_slot | w,
            });
        }
    }
    parent.clear();
    parent.extend(0..list.len() as u32);
    fn find(parent: &mut [u32], mut s: u32) -> u32 {
        while parent[s as usize] != s {
            let up = parent[parent[s as usize] as usize];
            parent[s as usize] = up;
            s = up;
        }
        s
    }
    for (s, &t) in links.iter().enumerate() {
        if t != NO_NEIGHBOR {
            let (a, b) = (find(parent, s as u32), find(parent, t));
            let (low, high) = (a.min(b), a.max(b));
            parent[high as usize] = low;
        }
    }
    let ordinary = |s: usize| faces[s].flags & GROUP_WITH_ANY == 0;
    roots.clear();
    roots.extend((0..list.len() as u32).map(|s| find(parent, s)));
    // A group is *simple* when all its projected tangents (and bitangents) lie strictly on one
    // side of their sum: then no two point exactly opposite and MikkTSpace's sub-groups are the
    // whole group. Otherwise each corner sums only the faces not opposite to its own (up to
    // EXACT_LIMIT members; larger groups are treated as simple).
    group_sums.clear();
    group_sums.resize(list.len(), (Vec3::ZERO, Vec3::ZERO, Vec4::ZERO));
    for s in 0..list.len() {
        if ordinary(s) && !degenerate(s) {
            let r = roots[s] as usize;
            group_sums[r].0 += scratch[s].tangent;
            group_sums[r].1 += scratch[s].bitangent;
            group_sums[r].2 += scratch[s].contribution;
        }
    }
    // Each group's members in ascending order, as a linked list (GPU: ROOT and NEXT).
    members.clear();
    members.resize(list.len(), 0);
    head.clear();
    head.resize(list.len(), NO_NEIGHBOR);
    next.clear();
    next.resize(list.len(), NO_NEIGHBOR);
    for s in (0..list.len()).rev() {
        if !degenerate(s) {
            let r = roots[s] as usize;
            members[r] += 1;
            next[s] = head[r];
            head[r] = s as u32;
        }
    }
    let (head, next) = (&*head, &*next);
    let group = |r: usize| {
        let first = Some(head[r]).filter(|&m| m != NO_NEIGHBOR);
        std::iter::successors(first, |&m| {
            Some(next[m as usize]).filter(|&n| n != NO_NEIGHBOR)
        })
        .map(|m| m as usize)
    };
    simple.clear();
    simple.resize(list.len(), true);
    sub_groups.clear();
    sub_groups.resize(list.len(), 0);
    for s in 0..list.len() {
        if ordinary(s) && !degenerate(s) && members[roots[s] as usize] <= EXACT_LIMIT {
            let r = roots[s] as usize;
            let (mt, mb, _) = group_sums[r];
            if !(dot(scratch[s].tangent, mt) > SIMPLE_MARGIN * max_abs(mt)
                && dot(scratch[s].bitangent, mb) > SIMPLE_MARGIN * max_abs(mb))
            {
                simple[r] = false;
            }
        }
    }
    debug_assert_eq!((frames.len(), vectors.len()), (list.len(), list.len()));
    for s in 0..list.len() {
        if degenerate(s) {
            continue;
        }
        let r = roots[s] as usize;
        if simple[r] && r != s {
            // Every member of a simple group has the root's frame (same sum, same word).
            frames[s] = frames[r];
            continue;
        }
        // The corner's sub-group: the ordinary members its sum takes, one bit per member in
        // group order (a group that is not simple has at most EXACT_LIMIT = 64). A simple
        // group's root takes them all.
        let (sum, sub_group) = if simple[r] {
            (group_sums[r].2, u64::MAX)
        } else {
            let exact = |slot: usize| topology.exact_directions(vertex, list[slot] as usize / 3);
            let (mut sum, mut sub_group) = (Vec4::ZERO, 0u64);
            for (bit, t) in group(r).enumerate() {
                if !ordinary(t) {
                    continue;
                }
                // A group-with-any corner takes every ordinary member; an ordinary one those
                // not opposite to it, read exactly only where the steady directions leave it
                // open ([`NEAR_OPPOSITE`]).
                let member = !ordinary(s)
                    || t == s
                    || !(undecided(&scratch[s], &scratch[t]) && {
                        let ([tangent, bitangent], [other_tangent, other_bitangent]) =
                            (exact(s), exact(t));
                        opposite(tangent, other_tangent) || opposite(bitangent, other_bitangent)
                    });
                if member {
                    sum += scratch[t].contribution;
                    sub_group |= 1 << bit;
                }
            }
            (sum, sub_group)
        };
        sub_groups[s] = sub_group;
        let w = if faces[s].preserving { 0 } else { W_NEGATIVE };
        let (t, fallback) = match final_tangent(n, sum) {
            Some(t) => (t, 0),
            None => (fallback_tangent(n), FALLBACK),
        };
        // The group word names the first member with the same sub-group (MikkTSpace's
        // CompareSubGroups): the same members, so the same sum, on any device.
        let first = group(r)
            .take_while(|&e| e != s)
            .find(|&e| sub_groups[e] == sub_group)
            .map_or(first_slot + s as u32, |e| first_slot + e as u32);
        frames[s] = CornerFrame {
            t: t.to_array(),
            group: first | w | fallback,
        };
    }
    // Degenerate corners copy the first ordinary corner's tangent but form their own group
    // (GROUP_ID), so that a group word's first slot is always its first corner; their w is their
    // face's ([`degenerate_face_w`]), so that the three corners of the face share it.
    let donor = (0..list.len()).find(|&s| !degenerate(s));
    let (t, fallback) = match donor {
        Some(s) => (frames[s].t, frames[s].group & FALLBACK),
        None => (fallback_tangent(n).to_array(), FALLBACK),
    };
    for (s, frame) in frames.iter_mut().enumerate() {
        if degenerate(s) {
            let face = list[s] as usize / 3;
            *frame = CornerFrame {
                t,
                group: GROUP_ID | fallback | degenerate_face_w(topology, face),
            };
        }
    }
    None
}

/// The w bit ([`W_NEGATIVE`] or 0) of every corner of degenerate face `face`: the orientation
/// of the first ordinary face (in corner order) at the welded vertex of its first corner that
/// has one, then its second, then its third; +1 when none has. GPU twin: `degenerate_face_w` in
/// `shaders/mikk_groups.comp`.
pub(super) fn degenerate_face_w(topology: &Topology, face: usize) -> u32 {
    for k in 0..3 {
        let vertex = topology.corners[3 * face + k] as usize;
        let ordinary = topology
            .adjacency
            .corners_of(vertex)
            .iter()
            .map(|&c| c as usize / 3)
            .find(|&f| topology.infos[f].flags & DEGENERATE == 0);
        if let Some(f) = ordinary {
            return if topology.preserving[f] {
                0
            } else {
                W_NEGATIVE
            };
        }
    }
    0
}
