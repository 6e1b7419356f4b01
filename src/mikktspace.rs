//! The CPU twin of the `mikktspace` algorithm: MikkTSpace's rules (Morten Mikkelsen's reference
//! C code, as ported by the `bevy_mikktspace` crate) restated as independent per-face and
//! per-vertex steps, so that the GPU backend runs the same steps as compute passes and every
//! step gives the same result on both. Tangents match what normal-map bakers (Blender,
//! Substance, xNormal, Marmoset, Unity) use.
//!
//! The steps (GPU pass in parentheses):
//!
//! 1. [`weld`] (`weld_insert`, `weld_resolve`): vertices with identical position, unit normal and
//!    UV bits (`-0.0` taken as `0.0`) are one *welded* vertex, named by its lowest index. The
//!    topology below is that of welded vertices ([`Adjacency`] over the welded index buffer).
//! 2. [`face_info`] (`mikk_faces`): a face is *degenerate* when two of its corners share a
//!    position; it takes no part in the math. Otherwise, with `d1 = p2 - p1`, `d2 = p3 - p1`
//!    and UV edges `(s1, t1)`, `(s2, t2)`: `area = s1 t2 - t1 s2`, the face is *orientation
//!    preserving* when `area > 0` and its tangent is `os = sign(area) * normalize(t2 d1 - t1 d2)`.
//!    A face with `|area|` or the tangent/bitangent magnitudes at most `f32::MIN_POSITIVE`
//!    *groups with any* (MikkTSpace's `GROUP_WITH_ANY`): it contributes nothing and joins
//!    whichever group reaches it.
//! 3. [`face_neighbors`] (`mikk_neighbors`): across each edge `a → b`, the neighbour is the
//!    lowest face with the edge `b → a`, provided this face is the lowest with `a → b`
//!    (so the relation is symmetric, and on manifold edges it is MikkTSpace's pairing).
//! 4. [`face_orientation`] (`mikk_orientation`): a group-with-any face takes the orientation of
//!    the lowest-numbered ordinary face reached by walking around each of its corners through
//!    group-with-any faces; with none, it is orientation preserving.
//! 5. [`vertex_groups`] (`mikk_groups`, one welded vertex each): the faces around the vertex
//!    form *groups*: connected through shared edges, with equal orientation. Each group's
//!    tangent is `normalize(Σ angle · normalize(os - n (n · os)))` over its ordinary faces,
//!    where `angle` is the corner angle measured in the tangent plane of the vertex normal `n`;
//!    `w` is +1 for orientation-preserving groups, -1 otherwise. As in MikkTSpace's
//!    *sub-groups*, a face whose projected tangent or bitangent points exactly opposite to this
//!    corner's face's is left out of this corner's sum (tested only in groups of at most
//!    [`EXACT_LIMIT`] members whose directions do not all lie on one side of their sum). A sum
//!    below [`CANCELLED`] of its summed angles is noise and takes the fallback. A degenerate
//!    face's corner copies the frame of the first ordinary corner of its welded vertex, in a
//!    group of its own.
//! 6. [`assemble`] (`mikk_assemble_count`, `mikk_assemble`): corners of one input vertex that
//!    belong to one group share an output vertex; each further group of the vertex adds a
//!    vertex after the `V` originals (vertex order, then order of first corner).
//!
//! **Fallback.** A group with no usable sum (only group-with-any faces, or sums that cancel),
//! a degenerate face with no ordinary neighbour and an isolated vertex get Duff et al.'s
//! orthonormal-basis tangent ([`crate::math::fallback_tangent`]); the last two with `w = +1`.
//!
//! Known differences from the C code, all on faces without a tangent of their own or on
//! non-manifold topology: MikkTSpace gives group-with-any faces the orientation of the first
//! group (in face order) that reaches them, and leaves corners no group reaches at `(1, 0, 0)`,
//! `w = -1` (tbn: the fallback), as it returns a zero vector where every face tangent is
//! parallel to the normal; it pairs the extra faces of a non-manifold edge among themselves;
//! it takes a degenerate corner's donor in its own reordered face list. Vector lengths are
//! taken after scaling by the largest component (no underflow), the final sum is re-projected
//! onto the tangent plane, and corner angles use [`arc_cosine`] (a polynomial, so that the GPU
//! computes the same bits).

use crate::error::{Error, MeshProblem, Result};
use crate::math::{dot, fallback_tangent, max_abs, normalized};
use crate::mesh::Adjacency;
use crate::normals::unit_normals;
use crate::parallel::{count_both, count_where, map_indices};
use crate::tangents::{Stats, Tangents};
use crate::view::{Attribute, MeshView};
use glam::{Vec2, Vec3, Vec4};
use std::borrow::Cow;

/// Face flag: the UV area is positive (MikkTSpace's `ORIENT_PRESERVING`).
pub const PRESERVING: u32 = 1;
/// Face flag: no usable tangent of its own; joins any group (`GROUP_WITH_ANY`).
pub const GROUP_WITH_ANY: u32 = 2;
/// Face flag: two corners share a position; excluded from everything.
pub const DEGENERATE: u32 = 4;
/// "No neighbour across this edge".
pub const NO_NEIGHBOR: u32 = u32::MAX;
/// Bits of [`CornerFrame::group`] that name the group (the welded-adjacency slot of its root).
pub const GROUP_ID: u32 = 0x3FFF_FFFF;
/// [`CornerFrame::group`] bit: `w = -1`.
pub const W_NEGATIVE: u32 = 1 << 30;
/// [`CornerFrame::group`] bit: the tangent is the fallback.
pub const FALLBACK: u32 = 1 << 31;

/// MikkTSpace's `NotZero`: larger in magnitude than the smallest normal `f32`.
#[inline]
fn not_zero(x: f32) -> bool {
    x.abs() > f32::MIN_POSITIVE
}

/// The weld key of vertex `v`: its position, unit normal and UV bits, with `-0.0` as `0.0`.
/// GPU twin: `weld_key` in `shaders/mikk_common.glsl`.
pub fn weld_key(
    positions: impl Attribute<3>,
    normals: &[[f32; 3]],
    uvs: impl Attribute<2>,
    v: usize,
) -> [u32; 8] {
    let [px, py, pz] = positions.at(v);
    let [nx, ny, nz] = normals[v];
    let [u, w] = uvs.at(v);
    [px, py, pz, nx, ny, nz, u, w].map(|x| (x + 0.0).to_bits())
}

/// Step 1: for each vertex, the lowest-numbered vertex with the same [`weld_key`].
///
/// The vertices are sorted by a hash of their key (`sort_by_hash`); within a run of equal
/// hashes, by key, so equal keys are adjacent and the first of each is the lowest vertex.
/// Sorting keeps the cost `n log n` whatever the keys (no hash-table worst case) and gives the
/// same answer on any thread count.
pub fn weld(
    positions: impl Attribute<3>,
    normals: &[[f32; 3]],
    uvs: impl Attribute<2>,
) -> Vec<u32> {
    let key = |v: u32| weld_key(positions, normals, uvs, v as usize);
    let order = sort_by_hash(map_indices(positions.count(), |v| {
        (key_hash(&key(v as u32)), v as u32)
    }));
    let mut welded = vec![0u32; positions.count()];
    let mut run: Vec<([u32; 8], u32)> = Vec::new();
    for same_hash in order.chunk_by(|a, b| a.0 == b.0) {
        if let [(_, v)] = same_hash {
            welded[*v as usize] = *v;
            continue;
        }
        run.clear();
        run.extend(same_hash.iter().map(|&(_, v)| (key(v), v)));
        run.sort_unstable();
        for same_key in run.chunk_by(|a, b| a.0 == b.0) {
            for &(_, v) in same_key {
                welded[v as usize] = same_key[0].1;
            }
        }
    }
    welded
}

/// `items` in ascending order, the result a full sort would give: each worker splits its share
/// of the items by the hash's top 6 bits; then each of those 64 partitions (in parallel) is
/// gathered from the shares in their order, counting-sorted by the next 10 bits inside its
/// own part of the output (a few hundred kilobytes, so the scattered writes stay in cache),
/// and each of those small buckets sorted.
fn sort_by_hash(mut items: Vec<(u64, u32)>) -> Vec<(u64, u32)> {
    const PARTITION_BITS: u32 = 6;
    const PARTITIONS: usize = 1 << PARTITION_BITS;
    const BUCKET_BITS: u32 = 10;
    let n = items.len();
    if n < 1 << 14 {
        items.sort_unstable();
        return items;
    }
    let partition = |hash: u64| (hash >> (64 - PARTITION_BITS)) as usize;
    let bucket = |hash: u64| {
        ((hash >> (64 - PARTITION_BITS - BUCKET_BITS)) & ((1 << BUCKET_BITS) - 1)) as usize
    };
    let shares = crate::parallel::parts(n);
    let share = n.div_ceil(shares);
    let split: Vec<Vec<Vec<(u64, u32)>>> = map_indices(shares, |k| {
        // Grown as they fill (measured: faster than reserving each partition's share).
        let mut out: Vec<Vec<(u64, u32)>> = (0..PARTITIONS).map(|_| Vec::new()).collect();
        for &item in &items[(k * share).min(n)..((k + 1) * share).min(n)] {
            out[partition(item.0)].push(item);
        }
        out
    });
    drop(items);
    let mut bounds = vec![0usize; PARTITIONS + 1];
    for p in 0..PARTITIONS {
        bounds[p + 1] = bounds[p] + split.iter().map(|parts| parts[p].len()).sum::<usize>();
    }
    let mut sorted = vec![(0u64, 0u32); n];
    crate::parallel::for_each_part(&mut sorted, &bounds, |p, out| {
        let members = || split.iter().flat_map(|parts| &parts[p]);
        let mut starts = vec![0usize; (1 << BUCKET_BITS) + 1];
        for &(hash, _) in members() {
            starts[bucket(hash) + 1] += 1;
        }
        for b in 0..1 << BUCKET_BITS {
            starts[b + 1] += starts[b];
        }
        let mut cursor = starts.clone();
        for &item in members() {
            let slot = &mut cursor[bucket(item.0)];
            out[*slot] = item;
            *slot += 1;
        }
        for b in 0..1 << BUCKET_BITS {
            out[starts[b]..starts[b + 1]].sort_unstable();
        }
    });
    sorted
}

/// A 64-bit hash of a weld key (multiply-rotate per word, then a final avalanche). Collisions
/// cost time, never correctness: [`weld`] compares whole keys within a run of equal hashes.
fn key_hash(key: &[u32; 8]) -> u64 {
    let mut h = 0x9E37_79B9_7F4A_7C15u64;
    for &word in key {
        h = (h ^ word as u64)
            .wrapping_mul(0x51_7c_c1_b7_27_22_0a_95)
            .rotate_left(29);
    }
    h ^= h >> 33;
    h = h.wrapping_mul(0xff51_afd7_ed55_8ccd);
    h ^ (h >> 33)
}

/// Step 2's output for one face. GPU twin: `face_vectors` in `shaders/mikk_common.glsl`
/// (the GPU keeps only the flags and recomputes the vectors where it needs them).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FaceInfo {
    /// The normalised, orientation-signed face tangent; zero when the face has none.
    pub os: [f32; 3],
    /// The normalised, orientation-signed face bitangent; zero when the face has none.
    pub ot: [f32; 3],
    /// [`PRESERVING`], [`GROUP_WITH_ANY`], [`DEGENERATE`].
    pub flags: u32,
}

/// Step 2 for face `face` (see the module docs).
pub fn face_info(
    positions: impl Attribute<3>,
    uvs: impl Attribute<2>,
    indices: &[u32],
    face: usize,
) -> FaceInfo {
    let corner = [0, 1, 2].map(|k| indices[face * 3 + k] as usize);
    let p = corner.map(|i| Vec3::from(positions.at(i)));
    if p[0] == p[1] || p[0] == p[2] || p[1] == p[2] {
        return FaceInfo {
            os: [0.0; 3],
            ot: [0.0; 3],
            flags: DEGENERATE | GROUP_WITH_ANY,
        };
    }
    let t = corner.map(|i| Vec2::from(uvs.at(i)));
    let (s1, t1) = (t[1].x - t[0].x, t[1].y - t[0].y);
    let (s2, t2) = (t[2].x - t[0].x, t[2].y - t[0].y);
    let d1 = p[1] - p[0];
    let d2 = p[2] - p[0];
    let area = s1 * t2 - t1 * s2;
    let os = d1 * t2 - d2 * t1;
    let ot = d2 * s1 - d1 * s2;
    let mut flags = if area > 0.0 { PRESERVING } else { 0 };
    let (mut tangent, mut bitangent) = (Vec3::ZERO, Vec3::ZERO);
    let usable = not_zero(area) && os.is_finite() && ot.is_finite();
    if usable {
        let sign = if area > 0.0 { 1.0 } else { -1.0 };
        let (os_unit, ot_unit) = (normalized(os), normalized(ot));
        // |os| / |area| and |ot| / |area| must be usable magnitudes; `normalized` is None only
        // for zero vectors, and the ratio test mirrors MikkTSpace's `NotZero(fMagS)`.
        let magnitude = |v: Vec3, unit: Option<Vec3>| match unit {
            Some(u) => not_zero(dot(v, u) / area.abs()),
            None => false,
        };
        if let Some(u) = os_unit {
            tangent = u * sign;
        }
        if let Some(u) = ot_unit {
            bitangent = u * sign;
        }
        if !(magnitude(os, os_unit) && magnitude(ot, ot_unit)) {
            flags |= GROUP_WITH_ANY;
        }
    } else {
        flags |= GROUP_WITH_ANY;
    }
    FaceInfo {
        os: tangent.to_array(),
        ot: bitangent.to_array(),
        flags,
    }
}

/// The welded vertex of each corner.
fn welded_corners(indices: &[u32], welded: &[u32]) -> Vec<u32> {
    indices.iter().map(|&v| welded[v as usize]).collect()
}

/// Step 3 for face `face`: its neighbour across edges 0→1, 1→2 and 2→0 (or [`NO_NEIGHBOR`]).
/// `corners` are the welded corners, `adjacency` their vertex-to-corner adjacency, `degenerate`
/// the [`DEGENERATE`] flag of each face.
pub fn face_neighbors(
    corners: &[u32],
    degenerate: &[bool],
    adjacency: &Adjacency,
    face: usize,
) -> [u32; 3] {
    if degenerate[face] {
        return [NO_NEIGHBOR; 3];
    }
    [0, 1, 2].map(|k| edge_neighbor(corners, degenerate, adjacency, face, k))
}

/// Step 3 for edge `k` (from corner `k` to corner `k + 1`) of non-degenerate face `face`: the
/// lowest non-degenerate face with the reverse edge, when `face` is the lowest with this one.
fn edge_neighbor(
    corners: &[u32],
    degenerate: &[bool],
    adjacency: &Adjacency,
    face: usize,
    k: usize,
) -> u32 {
    let a = corners[face * 3 + k];
    let b = corners[face * 3 + (k + 1) % 3];
    let (list_a, list_b) = (
        adjacency.corners_of(a as usize),
        adjacency.corners_of(b as usize),
    );
    // Scan the shorter row; each of its corners sits at `at` (a or b), so only the face's
    // two edges through that corner can be a -> b or b -> a.
    let (list, at_a) = if list_b.len() < list_a.len() {
        (list_b, false)
    } else {
        (list_a, true)
    };
    let other = if at_a { b } else { a };
    let (mut lowest_ab, mut lowest_ba) = (NO_NEIGHBOR, NO_NEIGHBOR);
    // Rows list corners, so faces, in ascending order: the first match is the lowest, and
    // the answer is known once a -> b is found on another face, or both are found.
    for &c in list {
        if lowest_ab != NO_NEIGHBOR && (lowest_ab != face as u32 || lowest_ba != NO_NEIGHBOR) {
            break;
        }
        let g = c / 3;
        if degenerate[g as usize] {
            continue;
        }
        let j = c as usize % 3;
        // The edges at -> next and previous -> at.
        let forward = corners[g as usize * 3 + (j + 1) % 3] == other;
        let backward = corners[g as usize * 3 + (j + 2) % 3] == other;
        let (ab, ba) = if at_a {
            (forward, backward)
        } else {
            (backward, forward)
        };
        if ab {
            lowest_ab = lowest_ab.min(g);
        }
        if ba {
            lowest_ba = lowest_ba.min(g);
        }
    }
    if lowest_ab == face as u32 {
        lowest_ba
    } else {
        NO_NEIGHBOR
    }
}

/// Rows longer than this take [`edge_neighbor`] per corner in [`all_face_neighbors`] (its
/// per-row search is quadratic).
const SHORT_ROW: usize = 32;

/// [`face_neighbors`] for every face, from the vertices' side: every edge a -> b of a face
/// has its corner at a, and a's row holds every face with a -> b (the corner's next vertex is
/// b) or b -> a (its previous vertex is b), lowest first; so one pass over each row answers
/// all the edges leaving its vertex. Vertex blocks run in parallel and write disjoint corners.
pub fn all_face_neighbors(
    corners: &[u32],
    degenerate: &[bool],
    adjacency: &Adjacency,
) -> Vec<[u32; 3]> {
    use std::sync::atomic::{AtomicU32, Ordering::Relaxed};
    const BLOCK: usize = 4096;
    let by_corner: Vec<AtomicU32> = map_indices(corners.len(), |_| AtomicU32::new(NO_NEIGHBOR));
    let vertex_count = adjacency.offsets.len() - 1;
    let block = |b: usize| {
        let (mut next, mut previous) = (Vec::new(), Vec::new());
        for a in b * BLOCK..((b + 1) * BLOCK).min(vertex_count) {
            let row = adjacency.corners_of(a);
            if row.len() > SHORT_ROW {
                for &c in row {
                    let (face, k) = (c as usize / 3, c as usize % 3);
                    if !degenerate[face] {
                        let neighbor = edge_neighbor(corners, degenerate, adjacency, face, k);
                        by_corner[c as usize].store(neighbor, Relaxed);
                    }
                }
                continue;
            }
            next.clear();
            previous.clear();
            for &c in row {
                let (g, j) = (c as usize / 3, c as usize % 3);
                // A degenerate face matches nothing (no vertex is NO_NEIGHBOR).
                let (n, p) = if degenerate[g] {
                    (NO_NEIGHBOR, NO_NEIGHBOR)
                } else {
                    (corners[g * 3 + (j + 1) % 3], corners[g * 3 + (j + 2) % 3])
                };
                next.push(n);
                previous.push(p);
            }
            for (e, &c) in row.iter().enumerate() {
                let b = next[e];
                if b == NO_NEIGHBOR {
                    continue;
                }
                // The first corner with a -> b exists (this one): its face must be this one.
                let lowest_ab = next.iter().position(|&n| n == b).unwrap_or(e);
                if row[lowest_ab] / 3 != c / 3 {
                    continue;
                }
                if let Some(lowest_ba) = previous.iter().position(|&p| p == b) {
                    by_corner[c as usize].store(row[lowest_ba] / 3, Relaxed);
                }
            }
        }
    };
    let blocks = vertex_count.div_ceil(BLOCK);
    #[cfg(feature = "parallel")]
    {
        use rayon::prelude::*;
        (0..blocks).into_par_iter().for_each(block);
    }
    #[cfg(not(feature = "parallel"))]
    (0..blocks).for_each(block);
    // Corner f * 3 + k is face f's edge k: the same words, reused in place (copied when the
    // allocation's capacity is not a whole number of faces).
    let by_corner: Vec<u32> = by_corner.into_iter().map(AtomicU32::into_inner).collect();
    bytemuck::allocation::try_cast_vec(by_corner).unwrap_or_else(|(_, words)| {
        words
            .chunks_exact(3)
            .map(|edges| [edges[0], edges[1], edges[2]])
            .collect()
    })
}

/// The slot of corner `c` in the ascending `row` that holds it: a branch-free count of the
/// smaller corners in a short row (the common fan of about six), a binary search otherwise.
#[inline]
fn slot_of(row: &[u32], c: u32) -> u32 {
    let slot = if row.len() <= SHORT_ROW {
        row.iter().map(|&r| u32::from(r < c)).sum()
    } else {
        row.partition_point(|&r| r < c) as u32
    };
    assert!(
        row.get(slot as usize) == Some(&c),
        "a neighbour across an edge at the vertex has a corner there"
    );
    slot
}

/// The corner (0, 1 or 2) of face `face` at welded vertex `vertex`.
#[inline]
fn corner_at(corners: &[u32], face: u32, vertex: u32) -> usize {
    let base = face as usize * 3;
    if corners[base] == vertex {
        0
    } else if corners[base + 1] == vertex {
        1
    } else {
        2
    }
}

/// Step 4 for face `face`: whether it is orientation preserving (see the module docs).
pub fn face_orientation(
    corners: &[u32],
    infos: &[FaceInfo],
    neighbors: &[[u32; 3]],
    adjacency: &Adjacency,
    face: usize,
) -> bool {
    let flags = infos[face].flags;
    if flags & GROUP_WITH_ANY == 0 || flags & DEGENERATE != 0 {
        return flags & PRESERVING != 0;
    }
    let mut best = NO_NEIGHBOR;
    for k in 0..3 {
        let vertex = corners[face * 3 + k];
        let limit = adjacency.corners_of(vertex as usize).len();
        for forward in [true, false] {
            let (mut current, mut corner) = (face as u32, k);
            for _ in 0..limit {
                let edge = if forward { corner } else { (corner + 2) % 3 };
                let next = neighbors[current as usize][edge];
                if next == NO_NEIGHBOR || next == face as u32 {
                    break;
                }
                if infos[next as usize].flags & GROUP_WITH_ANY == 0 {
                    best = best.min(next);
                    break;
                }
                corner = corner_at(corners, next, vertex);
                current = next;
            }
        }
    }
    if best == NO_NEIGHBOR {
        true
    } else {
        infos[best as usize].flags & PRESERVING != 0
    }
}

/// Step 5's output for one corner: its group's tangent and the group word
/// (id in [`GROUP_ID`], plus [`W_NEGATIVE`] and [`FALLBACK`]).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct CornerFrame {
    /// Unit tangent, orthogonal to the vertex normal.
    pub t: [f32; 3],
    /// Group id and flags.
    pub group: u32,
}

/// `v` projected onto the plane of unit `n` and normalised (left as it is when zero).
/// GPU twin: `project` in `shaders/mikk_common.glsl`.
pub fn project(n: Vec3, v: Vec3) -> Vec3 {
    let projected = v - n * dot(n, v);
    normalized(projected).unwrap_or(projected)
}

/// The angle-weighted, projected tangent of face `face`'s corner `k` at normal `n` (xyz) and
/// the angle (w). GPU twin: `corner_contribution` in `shaders/mikk_common.glsl`.
pub fn corner_contribution(
    positions: impl Attribute<3>,
    indices: &[u32],
    info: &FaceInfo,
    n: Vec3,
    face: usize,
    k: usize,
) -> Vec4 {
    let project = |v: Vec3| project(n, v);
    let position = |j: usize| Vec3::from(positions.at(indices[face * 3 + j] as usize));
    let p1 = position(k);
    let v1 = project(position((k + 2) % 3) - p1);
    let v2 = project(position((k + 1) % 3) - p1);
    let cos = dot(v1, v2);
    let cos = if cos.is_nan() {
        0.0
    } else {
        cos.clamp(-1.0, 1.0)
    };
    let angle = arc_cosine(cos);
    (project(Vec3::from(info.os)) * angle).extend(angle)
}

/// A group's sum is *cancelled* when its length is below this share of the summed angles: the
/// direction left is rounding noise, and the fallback is used instead.
pub const CANCELLED: f32 = 1e-4;

/// The unit tangent from a group's summed contributions (xyz) and angles (w): re-projected onto
/// the tangent plane, or `None` when the sum is zero, cancelled or parallel to `n`.
/// GPU twin: `final_tangent` in `shaders/mikk_common.glsl`.
pub fn final_tangent(n: Vec3, sum: Vec4) -> Option<Vec3> {
    let t = sum.truncate();
    let scale = max_abs(t);
    if !(t.is_finite() && scale > 0.0 && scale > CANCELLED * sum.w) {
        return None;
    }
    let s = t / scale;
    let projected = s - n * dot(n, s);
    if dot(projected, projected) > dot(s, s) * 1e-12 {
        normalized(projected)
    } else {
        None
    }
}

/// The polynomial of [`arc_cosine`], as published (a0 is 1.5707963050, not pi / 2).
#[allow(clippy::approx_constant)]
const ARC_COSINE_COEFFICIENTS: [f32; 8] = [
    1.570_796_3,
    -0.214_598_8,
    0.088_978_99,
    -0.050_174_303,
    0.030_891_88,
    -0.017_088_126,
    0.006_670_09,
    -0.001_262_491_1,
];

/// `acos(x)` for `x` in `[-1, 1]` from Abramowitz and Stegun 4.4.46 (error under 2e-8 before
/// rounding): `sqrt(1 - |x|)` times a degree-7 polynomial, reflected for negative `x`. Plain
/// `f32` operations only, so the GPU (`arc_cosine` in `shaders/mikk_common.glsl`) computes the
/// same bits where its `sqrt` is correctly rounded (lavapipe), instead of its own `acos`.
pub fn arc_cosine(x: f32) -> f32 {
    const A: [f32; 8] = ARC_COSINE_COEFFICIENTS;
    let a = x.abs();
    let mut p = A[7];
    for k in (0..7).rev() {
        p = p * a + A[k];
    }
    let r = (1.0 - a).sqrt() * p;
    if x < 0.0 {
        std::f32::consts::PI - r
    } else {
        r
    }
}

/// Everything steps 3-5 read.
pub struct Topology<'a> {
    /// Unit vertex normals.
    pub normals: &'a [[f32; 3]],
    /// Welded vertex of each corner.
    pub corners: &'a [u32],
    /// Adjacency of the welded vertices.
    pub adjacency: &'a Adjacency,
    /// Step 2 per face.
    pub infos: &'a [FaceInfo],
    /// Step 3 per face.
    pub neighbors: &'a [[u32; 3]],
    /// Step 4 per face.
    pub preserving: &'a [bool],
}

/// What [`vertex_groups`] needs of each slot (corner) of a welded vertex with normal `n`: the
/// face's tangent and bitangent projected on the tangent plane ([`project`]), and for an
/// ordinary face the [`corner_contribution`] (zero otherwise). See [`slot_vectors`].
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SlotVectors {
    /// `project(n, os)`.
    pub tangent: Vec3,
    /// `project(n, ot)`.
    pub bitangent: Vec3,
    /// The angle-weighted projected tangent (xyz) and the angle (w).
    pub contribution: Vec4,
}

/// The [`SlotVectors`] of welded vertex `vertex`'s slots, in row order, appended to `out`.
pub fn slot_vectors(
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
            tangent: project(n, Vec3::from(info.os)),
            bitangent: project(n, Vec3::from(info.ot)),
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

/// Scratch space of [`slot_vectors_batch`], reused from one call to the next: its inputs, in
/// lanes.
#[derive(Debug, Default)]
pub struct BatchScratch {
    lanes: Vec<[[f32; LANES]; 16]>,
}

/// [`slot_vectors`] for every welded vertex in `vertices`, appended to `out` in row order,
/// computed eight slots at a time: the same IEEE operations in the same order as the scalar
/// functions, lane by lane, so the same bits (lanes whose scalar code would take another branch
/// are computed anyway and replaced by that branch's value).
pub fn slot_vectors_batch(
    positions: impl Attribute<3>,
    indices: &[u32],
    topology: &Topology,
    vertices: std::ops::Range<usize>,
    scratch: &mut BatchScratch,
    out: &mut Vec<SlotVectors>,
) {
    use wide::f32x8;
    let adjacency = topology.adjacency;
    let (first, last) = (
        adjacency.offsets[vertices.start] as usize,
        adjacency.offsets[vertices.end] as usize,
    );
    let count = last - first;
    let padded = count.next_multiple_of(LANES);
    // Per slot: the normal, os, ot, the edges to the previous and next corner, and whether the
    // face is ordinary (1) or groups with any (0); written straight into the lanes, one block
    // of LANES slots per item (component-major), so that each lane vector is one load. The
    // lanes past the last slot keep what an earlier call left there: they are computed and
    // dropped.
    let lanes = &mut scratch.lanes;
    if lanes.len() < padded / LANES {
        lanes.resize(padded / LANES, [[0.0; LANES]; 16]);
    }
    let inputs = &mut lanes[..padded / LANES];
    let mut slot = 0;
    for vertex in vertices {
        let n = topology.normals[vertex];
        for &c in adjacency.corners_of(vertex) {
            let (face, k) = (c as usize / 3, c as usize % 3);
            let info = &topology.infos[face];
            let position = |j: usize| Vec3::from(positions.at(indices[face * 3 + j] as usize));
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
            let block = &mut inputs[slot / LANES];
            for (component, value) in record.into_iter().enumerate() {
                block[component][slot % LANES] = value;
            }
            slot += 1;
        }
    }
    type V = [f32x8; 3];
    let dot = |a: &V, b: &V| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    // `project`: `v - n (n . v)`, normalised as `normalized` does, else left as it is.
    let project = |n: &V, v: &V| -> V {
        let d = dot(n, v);
        let p = [v[0] - n[0] * d, v[1] - n[1] * d, v[2] - n[2] * d];
        let a = p.map(|x| x.abs());
        let scale = a[0].max(a[1]).max(a[2]);
        let infinity = f32x8::splat(f32::INFINITY);
        let usable = a[0].simd_lt(infinity)
            & a[1].simd_lt(infinity)
            & a[2].simd_lt(infinity)
            & scale.simd_gt(f32x8::ZERO);
        let s = p.map(|x| x / scale);
        let length = dot(&s, &s).sqrt();
        [0, 1, 2].map(|i| usable.bitselect(s[i] / length, p[i]))
    };
    const A: [f32; 8] = ARC_COSINE_COEFFICIENTS;
    out.reserve(count);
    for block in &*inputs {
        let lane = |i: usize| f32x8::new(block[i]);
        let n = [lane(0), lane(1), lane(2)];
        let tangent = project(&n, &[lane(3), lane(4), lane(5)]);
        let bitangent = project(&n, &[lane(6), lane(7), lane(8)]);
        // corner_contribution and arc_cosine.
        let v1 = project(&n, &[lane(9), lane(10), lane(11)]);
        let v2 = project(&n, &[lane(12), lane(13), lane(14)]);
        let cos = dot(&v1, &v2);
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
        let weighted = tangent.map(|t| ordinary.bitselect(t * angle, f32x8::ZERO));
        let angle = ordinary.bitselect(angle, f32x8::ZERO);
        let columns = |v: &V| v.map(|x| x.to_array());
        let (t, b, w) = (columns(&tangent), columns(&bitangent), columns(&weighted));
        let angle = angle.to_array();
        for l in 0..LANES {
            out.push(SlotVectors {
                tangent: Vec3::new(t[0][l], t[1][l], t[2][l]),
                bitangent: Vec3::new(b[0][l], b[1][l], b[2][l]),
                contribution: Vec4::new(w[0][l], w[1][l], w[2][l], angle[l]),
            });
        }
    }
    out.truncate(out.len() - (padded - count));
}

/// How far inside the half-space of their sum every member of a *simple* group must lie,
/// relative to the sum's largest component; `SIMPLE_MARGIN` in `shaders/mikk_common.glsl`.
pub const SIMPLE_MARGIN: f32 = 1e-3;

/// Groups with more members than this skip the sub-group test (it is quadratic) and sum all
/// their members, as a simple group does; `EXACT_LIMIT` in `shaders/mikk_common.glsl`.
pub const EXACT_LIMIT: usize = 64;

/// Scratch space of [`vertex_groups`], reused from one vertex to the next (no allocation per
/// vertex).
#[derive(Debug, Default)]
pub struct GroupScratch {
    slot_flags: Vec<u32>,
    parent: Vec<u32>,
    roots: Vec<u32>,
    group_sums: Vec<(Vec3, Vec3, Vec4)>,
    members: Vec<usize>,
    head: Vec<u32>,
    next: Vec<u32>,
    simple: Vec<bool>,
}

/// Step 5 for welded vertex `vertex`: writes the frames of its corners, in adjacency order, to
/// `frames` (one per corner of its row), from its slots' `vectors` ([`slot_vectors`]).
pub fn vertex_groups(
    topology: &Topology,
    vertex: usize,
    vectors: &[SlotVectors],
    work: &mut GroupScratch,
    frames: &mut [CornerFrame],
) {
    if let Some(group) = groups_of(topology, vertex, vectors, work, frames, true) {
        frames.fill(group.frame(topology.normals[vertex]));
    }
}

/// A vertex whose corners are all one simple group of ordinary faces, as [`groups_of`] finds
/// it: every corner's frame is the one from the group's sum and word.
#[derive(Debug, Clone, Copy)]
struct OneGroup {
    /// The group's summed contributions.
    sum: Vec4,
    /// The group word: the vertex's first slot and [`W_NEGATIVE`].
    word: u32,
}

impl OneGroup {
    /// The frame of every corner of the vertex, whose unit normal is `n`.
    fn frame(&self, n: [f32; 3]) -> CornerFrame {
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

/// [`vertex_groups`]; `shortcut` allows the path for a vertex with one simple group (the tests
/// compare it with the general path), which leaves `frames` to the caller and returns the
/// group (so that a caller with many vertices can finish them together, whose independent
/// divisions then overlap).
fn groups_of(
    topology: &Topology,
    vertex: usize,
    vectors: &[SlotVectors],
    work: &mut GroupScratch,
    frames: &mut [CornerFrame],
    shortcut: bool,
) -> Option<OneGroup> {
    let scratch = vectors;
    let GroupScratch {
        slot_flags,
        parent,
        roots,
        group_sums,
        members,
        head,
        next,
        simple,
    } = work;
    let Topology {
        normals,
        corners,
        adjacency,
        infos,
        neighbors,
        preserving,
    } = *topology;
    let list = adjacency.corners_of(vertex);
    let first_slot = adjacency.offsets[vertex];
    let n = Vec3::from(normals[vertex]);
    slot_flags.clear();
    slot_flags.extend(list.iter().map(|&c| infos[c as usize / 3].flags));
    let slot_flags = &*slot_flags;
    let degenerate = |s: usize| slot_flags[s] & DEGENERATE != 0;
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
    for (s, &c) in list.iter().enumerate() {
        let face = c / 3;
        if degenerate(s) {
            continue;
        }
        let next = neighbors[face as usize][(c % 3) as usize];
        if next == NO_NEIGHBOR || preserving[next as usize] != preserving[face as usize] {
            continue;
        }
        let next_corner = next * 3 + corner_at(corners, next, vertex as u32) as u32;
        let t = slot_of(list, next_corner);
        let (a, b) = (find(parent, s as u32), find(parent, t));
        let (low, high) = (a.min(b), a.max(b));
        parent[high as usize] = low;
    }
    // The common vertex: every face ordinary, one group, and the group simple. Its frames are
    // those of the general path below (the same sums in the same order, the word of its first
    // slot), found without the group lists.
    if shortcut
        && slot_flags.iter().all(|&f| f & GROUP_WITH_ANY == 0)
        && (0..list.len() as u32).all(|s| find(parent, s) == 0)
    {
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
            let w = match list.first() {
                Some(&c) if !preserving[c as usize / 3] => W_NEGATIVE,
                _ => 0,
            };
            return Some(OneGroup {
                sum,
                word: first_slot | w,
            });
        }
    }
    let ordinary = |s: usize| slot_flags[s] & GROUP_WITH_ANY == 0;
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
        let sum = if simple[r] || !ordinary(s) {
            group_sums[r].2
        } else {
            let mut sum = Vec4::ZERO;
            for t in group(r) {
                let member = t == s
                    || (dot(scratch[s].tangent, scratch[t].tangent) > -1.0
                        && dot(scratch[s].bitangent, scratch[t].bitangent) > -1.0);
                if ordinary(t) && member {
                    sum += scratch[t].contribution;
                }
            }
            sum
        };
        let w = if preserving[list[s] as usize / 3] {
            0
        } else {
            W_NEGATIVE
        };
        let (t, fallback) = match final_tangent(n, sum) {
            Some(t) => (t, 0),
            None => (fallback_tangent(n), FALLBACK),
        };
        // The group word names the first member of the group with the same tangent bits.
        let first = group(r)
            .take_while(|&e| e != s)
            .find(|&e| frames[e].t == t.to_array() && frames[e].group & FALLBACK == fallback)
            .map_or(first_slot + s as u32, |e| frames[e].group & GROUP_ID);
        frames[s] = CornerFrame {
            t: t.to_array(),
            group: first | w | fallback,
        };
    }
    // Degenerate corners copy the first ordinary corner's frame but form their own group
    // (GROUP_ID), so that a group word's first slot is always its first corner.
    let donor = (0..list.len()).find(|&s| !degenerate(s));
    let donor = donor
        .map(|s| CornerFrame {
            t: frames[s].t,
            group: GROUP_ID | (frames[s].group & (W_NEGATIVE | FALLBACK)),
        })
        .unwrap_or(CornerFrame {
            t: fallback_tangent(n).to_array(),
            group: GROUP_ID | FALLBACK,
        });
    for (s, frame) in frames.iter_mut().enumerate() {
        if degenerate(s) {
            *frame = donor;
        }
    }
    None
}

/// Step 6: output vertices per (input vertex, group), the new index buffer and the statistics.
/// `slot_frames` are the corner frames in the order of `welded_adjacency`'s slots (as
/// [`vertex_groups`] writes them), `adjacency` that of the input vertices.
///
/// Blocks of input vertices run in parallel: each numbers its extra output vertices from zero
/// (`EXTRA` marks such a number in the index buffer), and once every block's count is known
/// the marked corners get their final numbers, so the output is the same as one pass in vertex
/// order.
#[allow(clippy::too_many_arguments)]
pub fn assemble(
    mesh: &MeshView,
    normals: &[[f32; 3]],
    adjacency: &Adjacency,
    welded: &[u32],
    welded_adjacency: &Adjacency,
    slot_frames: &[CornerFrame],
    infos: &[FaceInfo],
    preserving: &[bool],
) -> Tangents {
    assemble_with(
        mesh,
        normals,
        adjacency,
        welded,
        welded_adjacency,
        FramesOf::Computed(slot_frames),
        infos,
        preserving,
    )
}

/// What one worker reuses from one block of vertices to the next in steps 5 and 6.
#[derive(Default)]
struct BlockScratch {
    groups: GroupScratch,
    batch: BatchScratch,
    vectors: Vec<SlotVectors>,
    /// The block's vertices with [`OneGroup`] and their group.
    one_group: Vec<(usize, OneGroup)>,
    /// The block's frames ([`FramesOf::PerBlock`]).
    frames: Vec<CornerFrame>,
}

/// Step 5 for a block of vertices: `fill(vertices, frames, scratch)` writes the frames of
/// every slot of their rows.
trait FillBlock: Fn(std::ops::Range<usize>, &mut [CornerFrame], &mut BlockScratch) + Sync {}
impl<F: Fn(std::ops::Range<usize>, &mut [CornerFrame], &mut BlockScratch) + Sync> FillBlock for F {}

/// Where [`assemble_with`] finds a block's corner frames.
#[derive(Clone, Copy)]
enum FramesOf<'a> {
    /// Every welded row's frames, in slot order.
    Computed(&'a [CornerFrame]),
    /// Nothing was welded (each vertex is its own welded vertex): each block of vertices
    /// computes its own rows' frames (`fill(vertices, frames)`, one per slot of the block's
    /// rows), so steps 5 and 6 run in one pass over the block, without an array of every
    /// slot's frame.
    PerBlock(&'a (dyn FillBlock + 'a)),
}

/// [`assemble`], with the frames from `frames_of`.
#[allow(clippy::too_many_arguments)]
fn assemble_with(
    mesh: &MeshView,
    normals: &[[f32; 3]],
    adjacency: &Adjacency,
    welded: &[u32],
    welded_adjacency: &Adjacency,
    frames_of: FramesOf,
    infos: &[FaceInfo],
    preserving: &[bool],
) -> Tangents {
    use std::sync::atomic::{AtomicU32, Ordering::Relaxed};
    const BLOCK: usize = 4096;
    let vertex_count = mesh.vertex_count();
    let mut tangents = vec![[0.0f32; 4]; vertex_count];
    let mut fallback = vec![false; vertex_count];
    // Each corner belongs to one input vertex, so the blocks write disjoint corners.
    let corner_outputs: Vec<AtomicU32> = map_indices(mesh.indices.len(), |_| AtomicU32::new(0));
    let finish = |frame: &CornerFrame| {
        let w = if frame.group & W_NEGATIVE != 0 {
            -1.0
        } else {
            1.0
        };
        [frame.t[0], frame.t[1], frame.t[2], w]
    };
    // One block: its vertices' own tangents and flags, and its extra vertices in order.
    let block =
        |scratch: &mut BlockScratch,
         (b, (tangents, fallback)): (usize, (&mut [[f32; 4]], &mut [bool]))| {
            let mut extras: Vec<([f32; 4], bool, u32)> = Vec::new();
            let mut distinct: Vec<(u32, u32)> = Vec::new();
            let vertices = b * BLOCK..b * BLOCK + tangents.len();
            let mut block_frames = std::mem::take(&mut scratch.frames);
            // `slot_frames[slot - first_slot]` is the frame of welded slot `slot`.
            let (slot_frames, first_slot) = match frames_of {
                FramesOf::Computed(all) => (all, 0),
                FramesOf::PerBlock(fill) => {
                    let rows = welded_adjacency.offsets[vertices.start] as usize
                        ..welded_adjacency.offsets[vertices.end] as usize;
                    // Every slot's frame is written by `fill`.
                    block_frames.resize(rows.len(), <CornerFrame as bytemuck::Zeroable>::zeroed());
                    fill(vertices, &mut block_frames[..rows.len()], scratch);
                    (&block_frames[..rows.len()], rows.start)
                }
            };
            for (i, (tangent, is_fallback)) in
                tangents.iter_mut().zip(fallback.iter_mut()).enumerate()
            {
                let v = b * BLOCK + i;
                let list = adjacency.corners_of(v);
                if list.is_empty() {
                    let t = fallback_tangent(Vec3::from(normals[v]));
                    *tangent = [t.x, t.y, t.z, 1.0];
                    *is_fallback = true;
                    continue;
                }
                distinct.clear();
                // A group word names the slot of its first corner in the welded row (degenerate
                // corners: GROUP_ID, one vertex for all of them); when the vertex is its welded
                // vertex's only member that corner is found at once, as `mikk_assemble.comp` does,
                // else by a search of the vertex's earlier groups.
                let welded_list = welded_adjacency.corners_of(welded[v] as usize);
                let alone = welded[v] as usize == v && welded_list.len() == list.len();
                let welded_row = welded_adjacency.offsets[welded[v] as usize] as usize;
                let mut degenerate_out = None;
                for (k, &c) in list.iter().enumerate() {
                    // The corner's slot in its welded row: the same position when the rows are one.
                    let slot = if alone {
                        welded_row + k
                    } else {
                        welded_row
                            + welded_list
                                .binary_search(&c)
                                .expect("every corner of a vertex is in its welded vertex's row")
                    };
                    let frame = &slot_frames[slot - first_slot];
                    let id = frame.group & GROUP_ID;
                    let earlier = if id == GROUP_ID {
                        degenerate_out
                    } else if alone {
                        let leader = welded_adjacency.corners[id as usize];
                        (leader != c).then(|| corner_outputs[leader as usize].load(Relaxed))
                    } else {
                        distinct
                            .iter()
                            .find(|(group, _)| *group == frame.group)
                            .map(|&(_, out)| out)
                    };
                    let out = earlier.unwrap_or_else(|| {
                        let flagged = frame.group & FALLBACK != 0;
                        let out = if distinct.is_empty() {
                            *tangent = finish(frame);
                            *is_fallback = flagged;
                            v as u32
                        } else {
                            extras.push((finish(frame), flagged, v as u32));
                            EXTRA | (extras.len() - 1) as u32
                        };
                        distinct.push((frame.group, out));
                        out
                    });
                    if id == GROUP_ID {
                        degenerate_out = Some(out);
                    }
                    corner_outputs[c as usize].store(out, Relaxed);
                }
            }
            scratch.frames = block_frames;
            extras
        };
    #[cfg(feature = "parallel")]
    let extras: Vec<Vec<([f32; 4], bool, u32)>> = {
        use rayon::prelude::*;
        tangents
            .par_chunks_mut(BLOCK)
            .zip(fallback.par_chunks_mut(BLOCK))
            .enumerate()
            .map_init(BlockScratch::default, block)
            .collect()
    };
    #[cfg(not(feature = "parallel"))]
    let extras: Vec<Vec<([f32; 4], bool, u32)>> = {
        let mut scratch = BlockScratch::default();
        tangents
            .chunks_mut(BLOCK)
            .zip(fallback.chunks_mut(BLOCK))
            .enumerate()
            .map(|item| block(&mut scratch, item))
            .collect()
    };
    // Room for the extra vertices at once (pushing them one by one would double the arrays).
    let extra_count: usize = extras.iter().map(Vec::len).sum();
    tangents.reserve_exact(extra_count);
    fallback.reserve_exact(extra_count);
    let mut source: Vec<u32> = Vec::with_capacity(vertex_count + extra_count);
    source.extend(0..vertex_count as u32);
    let mut first_extra = Vec::with_capacity(extras.len());
    for block_extras in &extras {
        first_extra.push(tangents.len() as u32);
        for &(tangent, flagged, v) in block_extras {
            tangents.push(tangent);
            fallback.push(flagged);
            source.push(v);
        }
    }
    let indices = map_indices(mesh.indices.len(), |c| {
        let out = corner_outputs[c].load(Relaxed);
        if out & EXTRA != 0 {
            first_extra[mesh.indices[c] as usize / BLOCK] + (out & !EXTRA)
        } else {
            out
        }
    });
    let (degenerate_faces, mirrored_faces) = count_both(
        infos.len(),
        |f| infos[f].flags & (GROUP_WITH_ANY | DEGENERATE) != 0,
        |f| infos[f].flags & DEGENERATE == 0 && !preserving[f],
    );
    let fallback_vertices = count_where(&fallback, |&f| f);
    Tangents {
        morph_targets: Vec::new(),
        stats: Stats {
            triangles: mesh.triangle_count(),
            vertices_in: vertex_count,
            vertices_out: tangents.len(),
            split_vertices: tangents.len() - vertex_count,
            degenerate_faces,
            mirrored_faces,
            fallback_vertices,
        },
        tangents,
        indices,
        source,
        fallback,
    }
}

/// Marks an extra output vertex's number within its block in [`assemble`]'s corner outputs;
/// input vertex numbers stay below it ([`compute`] refuses larger meshes).
const EXTRA: u32 = 1 << 31;

/// Validates the mesh and runs steps 1-6 on the CPU (rayon across faces and vertices; the
/// result does not depend on the thread count). `context` names the mesh in errors.
pub fn compute<'a>(mesh: impl Into<MeshView<'a>>, context: &str) -> Result<Tangents> {
    let mesh = &mesh.into();
    match mesh.packed() {
        Some((positions, uvs)) => compute_with(mesh, positions, uvs, context),
        None => compute_with(mesh, mesh.positions, mesh.uvs, context),
    }
}

/// [`compute`], reading positions and uvs through `positions` and `uvs` (the mesh's own).
fn compute_with(
    mesh: &MeshView,
    positions: impl Attribute<3>,
    uvs: impl Attribute<2>,
    context: &str,
) -> Result<Tangents> {
    crate::tangents::validate(mesh, context)?;
    let largest = mesh.indices.len().max(mesh.vertex_count());
    if largest > GROUP_ID as usize {
        return Err(Error::InvalidMesh {
            context: context.to_string(),
            problem: MeshProblem::TooLarge {
                count: largest,
                limit: GROUP_ID as usize,
            },
        });
    }
    let vertex_adjacency = Adjacency::build(mesh.indices, mesh.vertex_count());
    let normals = unit_normals(*mesh, &vertex_adjacency);
    let welded = weld(positions, &normals, uvs);
    // Most files are already welded: then the welded topology is the input's.
    let nothing_welded = welded.iter().enumerate().all(|(v, &w)| w as usize == v);
    let (corners, adjacency) = if nothing_welded {
        (
            Cow::Borrowed(mesh.indices),
            Cow::Borrowed(&vertex_adjacency),
        )
    } else {
        let corners = welded_corners(mesh.indices, &welded);
        let adjacency = Adjacency::build(&corners, mesh.vertex_count());
        (Cow::Owned(corners), Cow::Owned(adjacency))
    };
    let infos: Vec<FaceInfo> = map_indices(mesh.triangle_count(), |f| {
        face_info(positions, uvs, mesh.indices, f)
    });
    let degenerate: Vec<bool> = map_indices(infos.len(), |f| infos[f].flags & DEGENERATE != 0);
    let neighbors = all_face_neighbors(&corners, &degenerate, &adjacency);
    drop(degenerate);
    let preserving: Vec<bool> = map_indices(mesh.triangle_count(), |f| {
        face_orientation(&corners, &infos, &neighbors, &adjacency, f)
    });
    let topology = Topology {
        normals: &normals,
        corners: &corners,
        adjacency: &adjacency,
        infos: &infos,
        neighbors: &neighbors,
        preserving: &preserving,
    };
    let offsets = &adjacency.offsets;
    // Step 5 for a range of welded vertices: the frames of their rows' slots.
    let frames_of_rows = |vertex_range: std::ops::Range<usize>,
                          frames: &mut [CornerFrame],
                          scratch: &mut BlockScratch| {
        let BlockScratch {
            groups,
            batch,
            vectors,
            one_group,
            ..
        } = scratch;
        vectors.clear();
        slot_vectors_batch(
            positions,
            mesh.indices,
            &topology,
            vertex_range.clone(),
            batch,
            vectors,
        );
        let first = offsets[vertex_range.start] as usize;
        let row =
            |vertex: usize| offsets[vertex] as usize - first..offsets[vertex + 1] as usize - first;
        one_group.clear();
        for vertex in vertex_range {
            let slots = row(vertex);
            let frames = &mut frames[slots.clone()];
            if let Some(group) = groups_of(&topology, vertex, &vectors[slots], groups, frames, true)
            {
                one_group.push((vertex, group));
            }
        }
        for &(vertex, group) in &*one_group {
            frames[row(vertex)].fill(group.frame(normals[vertex]));
        }
    };
    let slot_frames;
    let frames_of = if nothing_welded {
        FramesOf::PerBlock(&frames_of_rows)
    } else {
        slot_frames = fill_rows(offsets, frames_of_rows);
        FramesOf::Computed(&slot_frames)
    };
    Ok(assemble_with(
        mesh,
        &normals,
        &vertex_adjacency,
        &welded,
        &adjacency,
        frames_of,
        &infos,
        &preserving,
    ))
}

/// One item per adjacency slot: runs `fill(vertices, items, scratch)` over blocks of vertices
/// (in parallel with the `parallel` feature), `items` being the block's slots of the one
/// output array and `scratch` reused by one worker from block to block.
fn fill_rows<T: Send + bytemuck::Zeroable + Clone, S: Default>(
    offsets: &[u32],
    fill: impl Fn(std::ops::Range<usize>, &mut [T], &mut S) + Sync + Send,
) -> Vec<T> {
    const BLOCK: usize = 2048;
    let vertices = offsets.len() - 1;
    // Zeroed pages, first touched by the block that writes them (in parallel).
    let mut out: Vec<T> = bytemuck::zeroed_vec(offsets[vertices] as usize);
    let mut blocks = Vec::with_capacity(vertices.div_ceil(BLOCK));
    let mut rest = &mut out[..];
    for start in (0..vertices).step_by(BLOCK) {
        let range = start..(start + BLOCK).min(vertices);
        let (items, tail) = rest.split_at_mut((offsets[range.end] - offsets[range.start]) as usize);
        rest = tail;
        blocks.push((range, items));
    }
    #[cfg(feature = "parallel")]
    if blocks.len() > 1 {
        use rayon::prelude::*;
        blocks
            .into_par_iter()
            .for_each_init(S::default, |scratch, (range, items)| {
                fill(range, items, scratch)
            });
        return out;
    }
    let mut scratch = S::default();
    blocks
        .into_iter()
        .for_each(|(range, items)| fill(range, items, &mut scratch));
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::view::{Strided, Uvs};
    use crate::Mesh;

    #[test]
    fn batched_slot_vectors_have_the_scalar_bits() {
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
        for mesh in [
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
        ] {
            let view = MeshView::from(&mesh);
            let adjacency = Adjacency::build(&mesh.indices, mesh.vertex_count());
            let normals = unit_normals(&mesh, &adjacency);
            let infos: Vec<FaceInfo> = (0..mesh.triangle_count())
                .map(|f| face_info(view.positions, view.uvs, view.indices, f))
                .collect();
            let topology = Topology {
                normals: &normals,
                corners: &mesh.indices,
                adjacency: &adjacency,
                infos: &infos,
                neighbors: &[],
                preserving: &[],
            };
            let (mut scalar, mut batched) = (Vec::new(), Vec::new());
            for vertex in 0..mesh.vertex_count() {
                slot_vectors(view.positions, view.indices, &topology, vertex, &mut scalar);
            }
            // Ranges that start and end inside a lane group, of changing lengths, with one
            // scratch (so a short range follows a long one that left lanes behind).
            let mut scratch = BatchScratch::default();
            let (mut start, mut lengths) = (0, [40, 13, 5].into_iter().cycle());
            while start < mesh.vertex_count() {
                let end = (start + lengths.next().unwrap()).min(mesh.vertex_count());
                slot_vectors_batch(
                    view.positions,
                    view.indices,
                    &topology,
                    start..end,
                    &mut scratch,
                    &mut batched,
                );
                start = end;
            }
            let bits = |v: &SlotVectors| {
                let [t, b] = [v.tangent, v.bitangent].map(|x| x.to_array().map(f32::to_bits));
                (t, b, v.contribution.to_array().map(f32::to_bits))
            };
            assert_eq!(scalar.len(), batched.len());
            for (slot, (a, b)) in scalar.iter().zip(&batched).enumerate() {
                assert_eq!(bits(a), bits(b), "slot {slot}: {a:?} vs {b:?}");
            }
        }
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
            let adjacency = Adjacency::build(&mesh.indices, mesh.vertex_count());
            let normals = unit_normals(&mesh, &adjacency);
            let triangles = 0..mesh.triangle_count();
            let infos: Vec<FaceInfo> = triangles
                .clone()
                .map(|f| face_info(view.positions, view.uvs, view.indices, f))
                .collect();
            let degenerate: Vec<bool> = infos.iter().map(|i| i.flags & DEGENERATE != 0).collect();
            let neighbors: Vec<[u32; 3]> = triangles
                .clone()
                .map(|f| face_neighbors(&mesh.indices, &degenerate, &adjacency, f))
                .collect();
            let preserving: Vec<bool> = triangles
                .map(|f| face_orientation(&mesh.indices, &infos, &neighbors, &adjacency, f))
                .collect();
            let topology = Topology {
                normals: &normals,
                corners: &mesh.indices,
                adjacency: &adjacency,
                infos: &infos,
                neighbors: &neighbors,
                preserving: &preserving,
            };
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
                let general =
                    groups_of(&topology, vertex, &vectors, &mut work, &mut without, false);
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
            let degenerate: Vec<bool> = (0..mesh.triangle_count())
                .map(|f| {
                    face_info(view.positions, view.uvs, view.indices, f).flags & DEGENERATE != 0
                })
                .collect();
            let one_by_one: Vec<[u32; 3]> = (0..mesh.triangle_count())
                .map(|f| face_neighbors(&mesh.indices, &degenerate, &adjacency, f))
                .collect();
            let all = all_face_neighbors(&mesh.indices, &degenerate, &adjacency);
            assert_eq!(all, one_by_one);
            assert!(all.iter().flatten().any(|&n| n != NO_NEIGHBOR));
        }
    }

    #[test]
    fn sorting_by_hash_buckets_is_a_full_sort() {
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut random = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        for n in [0, 1, 2, 7, 100, 5000, 70_000] {
            // Spread hashes, hashes sharing their top bits, and repeated hashes.
            for shape in 0..3 {
                let items: Vec<(u64, u32)> = (0..n as u32)
                    .map(|v| {
                        let h = random();
                        let h = match shape {
                            0 => h,
                            1 => h >> 20,
                            _ => h % 5,
                        };
                        (h, v ^ 0x55)
                    })
                    .collect();
                let mut expected = items.clone();
                expected.sort_unstable();
                assert_eq!(sort_by_hash(items), expected, "{n} items, shape {shape}");
            }
        }
    }

    #[test]
    fn weld_names_the_lowest_identical_vertex() {
        let positions = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [-0.0, 0.0, 0.0]];
        let normals = [[0.0, 0.0, 1.0]; 3];
        let uvs = [[0.0, 0.0], [1.0, 0.0], [0.0, -0.0]];
        let (positions, uvs) = (Strided::from_slice(&positions), Strided::from_slice(&uvs));
        assert_eq!(weld(positions, &normals, Uvs::v_up(uvs)), vec![0, 1, 0]);
    }
}
