//! Steps 2-4: what each face is (degenerate, group-with-any, its tangent), its neighbours
//! across edges and the orientation of faces without a tangent of their own.

use super::{DEGENERATE, GROUP_WITH_ANY, NO_NEIGHBOR, PRESERVING};
use crate::math::{dot, normalized};
use crate::mesh::Adjacency;
use crate::parallel::map_indices;
use crate::view::Attribute;
use glam::{Vec2, Vec3};

/// MikkTSpace's `NotZero`: larger in magnitude than the smallest normal `f32`.
#[inline]
fn not_zero(x: f32) -> bool {
    x.abs() > f32::MIN_POSITIVE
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
pub(super) fn welded_corners(indices: &[u32], welded: &[u32]) -> Vec<u32> {
    indices.iter().map(|&v| welded[v as usize]).collect()
}

/// Step 3 for face `face`: its neighbour across edges 0→1, 1→2 and 2→0 (or [`NO_NEIGHBOR`]).
/// `corners` are the welded corners, `adjacency` their vertex-to-corner adjacency, `degenerate`
/// the [`DEGENERATE`] flag of each face.
#[cfg_attr(
    not(test),
    expect(
        dead_code,
        reason = "the one-item statement of the step; compute runs its batched twin, held to it by the unit tests"
    )
)]
pub(crate) fn face_neighbors(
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
pub(crate) fn all_face_neighbors(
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
pub(super) fn slot_of(row: &[u32], c: u32) -> u32 {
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
pub(super) fn corner_at(corners: &[u32], face: u32, vertex: u32) -> usize {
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
pub(crate) fn face_orientation(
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
