//! Step 5: the groups of faces around each welded vertex and their tangents.

use super::faces::{row_links, signed_face_vectors, FaceInfo, SlotFace};
#[cfg(test)]
use super::frames::{corner_contribution, steady_direction};
use super::frames::{exact_projection, final_tangent, opposite, CornerFrame};
use super::weld::WeldNormals;
use super::{DEGENERATE, FALLBACK, GROUP_ID, GROUP_WITH_ANY, NO_NEIGHBOR, W_NEGATIVE};
use crate::math::{dot, fallback_tangent, max_abs};
use crate::mesh::Adjacency;
#[cfg(test)]
use crate::view::Attribute;
use crate::view::MeshView;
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
    ordinary_bits: Vec<u64>,
    opposed: Vec<u64>,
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

/// A vertex whose corners are all one group of ordinary faces that every corner sums whole
/// (simple, or with no two members opposite), as [`groups_of`] finds it: every corner's frame
/// is the one from the group's sum and word.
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

/// Whether slots `a` and `b` of welded vertex `vertex`, both ordinary faces, are opposite:
/// read exactly only where their steady directions leave it open ([`undecided`]).
fn opposed_slots(
    topology: &Topology,
    vertex: usize,
    vectors: &[SlotVectors],
    a: usize,
    b: usize,
) -> bool {
    undecided(&vectors[a], &vectors[b]) && {
        let list = topology.adjacency.corners_of(vertex);
        let exact = |slot: usize| topology.exact_directions(vertex, list[slot] as usize / 3);
        let ([tangent, bitangent], [other_tangent, other_bitangent]) = (exact(a), exact(b));
        opposite(tangent, other_tangent) || opposite(bitangent, other_bitangent)
    }
}

/// Whether two of welded vertex `vertex`'s slots, all ordinary faces, are [`opposed_slots`].
fn any_pair_opposite(topology: &Topology, vertex: usize, vectors: &[SlotVectors]) -> bool {
    let slots = vectors.len();
    (0..slots).any(|a| (a + 1..slots).any(|b| opposed_slots(topology, vertex, vectors, a, b)))
}

/// [`vertex_groups`]; `shortcut` allows the path for a vertex of one group summed whole (the
/// tests compare it with the general path), which leaves `frames` to the caller and returns the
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
        ordinary_bits,
        opposed,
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
    // The common vertex: every face ordinary, one group, and the group simple or with no two
    // members opposite. Its frames are those of the general path below (the same sums in the
    // same order, the word of its first slot), found without the group lists.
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
        // A group that is not simple but has no two members opposite gives every corner the
        // sub-group of all members: the same sum and word as a simple group (steep or noisy
        // surfaces, where a projection runs short, have many such vertices).
        if simple || !any_pair_opposite(topology, vertex, scratch) {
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
    // For each group that is not simple, its ordinary members' bits (their places in group
    // order) and, for each such member, the bits of the ordinary members opposite to it, each
    // pair tested once (the test is symmetric): read exactly only where the steady directions
    // leave it open ([`NEAR_OPPOSITE`]).
    ordinary_bits.clear();
    ordinary_bits.resize(list.len(), 0);
    opposed.clear();
    opposed.resize(list.len(), 0);
    for r in (0..list.len()).filter(|&r| roots[r] as usize == r && !simple[r]) {
        for (i, a) in group(r).enumerate().filter(|&(_, a)| ordinary(a)) {
            ordinary_bits[r] |= 1 << i;
            for (j, b) in group(r).enumerate().skip(i + 1) {
                if ordinary(b) && opposed_slots(topology, vertex, scratch, a, b) {
                    opposed[a] |= 1 << j;
                    opposed[b] |= 1 << i;
                }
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
            // A group-with-any corner takes every ordinary member; an ordinary one those not
            // opposite to it (never itself), summed in group order.
            let sub_group = if ordinary(s) {
                ordinary_bits[r] & !opposed[s]
            } else {
                ordinary_bits[r]
            };
            let sum = group(r)
                .enumerate()
                .filter(|&(bit, _)| sub_group >> bit & 1 != 0)
                .fold(Vec4::ZERO, |sum, (_, t)| sum + scratch[t].contribution);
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
