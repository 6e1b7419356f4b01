//! Steps 2-4: what each face is (degenerate, group-with-any, its tangent), its neighbours
//! across edges and the orientation of faces without a tangent of their own.

use super::{DEGENERATE, GROUP_WITH_ANY, NO_NEIGHBOR, PRESERVING};
use crate::lanes::{self, Kernel, Lanes, Lanes3};
use crate::math::{dot, normalized, normalized_lanes};
use crate::mesh::Adjacency;
use crate::view::Attribute;
use glam::{Vec2, Vec3};

/// MikkTSpace's `NotZero`: larger in magnitude than the smallest normal `f32`.
#[inline]
fn not_zero(x: f32) -> bool {
    x.abs() > f32::MIN_POSITIVE
}

/// Step 2's output for one face. GPU twin: `face_vectors` in `shaders/mikk_common.glsl`
/// (the GPU keeps only the flags and recomputes the vectors where it needs them).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct FaceInfo {
    /// The normalised, orientation-signed face tangent; zero when the face has none.
    pub os: [f32; 3],
    /// The normalised, orientation-signed face bitangent; zero when the face has none.
    pub ot: [f32; 3],
    /// `PRESERVING`, [`GROUP_WITH_ANY`], [`DEGENERATE`].
    pub flags: u32,
}

/// Step 2's unnormalised face tangent `os`, bitangent `ot` and UV `area` from the corners'
/// positions `p` and uvs `t`.
#[inline]
fn unnormalised_vectors(p: [Vec3; 3], t: [Vec2; 3]) -> (Vec3, Vec3, f32) {
    let (s1, t1) = (t[1].x - t[0].x, t[1].y - t[0].y);
    let (s2, t2) = (t[2].x - t[0].x, t[2].y - t[0].y);
    let d1 = p[1] - p[0];
    let d2 = p[2] - p[0];
    let area = s1 * t2 - t1 * s2;
    (d1 * t2 - d2 * t1, d2 * s1 - d1 * s2, area)
}

/// Face `face`'s `os` and `ot` before normalisation, times the sign of its UV area (`-1` unless
/// it is positive): the directions of [`FaceInfo::os`] and [`FaceInfo::ot`] from exact
/// operations only, which step 5's "opposite" test reads ([`super::frames::opposite`]).
/// GPU twin: `signed_face_vectors` in `shaders/mikk_common.glsl`.
pub(crate) fn signed_face_vectors(
    positions: impl Attribute<3>,
    uvs: impl Attribute<2>,
    indices: &[u32],
    face: usize,
) -> [Vec3; 2] {
    let corner = [0, 1, 2].map(|k| indices[face * 3 + k] as usize);
    let p = corner.map(|i| Vec3::from(positions.at(i)));
    let t = corner.map(|i| Vec2::from(uvs.at(i)));
    let (os, ot, area) = unnormalised_vectors(p, t);
    if area > 0.0 {
        [os, ot]
    } else {
        [-os, -ot]
    }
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
    let (os, ot, area) = unnormalised_vectors(p, t);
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

/// Faces of one block of [`face_infos`].
const LANES: usize = 8;

/// [`face_info`] for faces `first..first + out.len()`, written to `out`, eight faces at a time:
/// the same IEEE operations in the same order as [`face_info`], lane by lane, so the same bits
/// (every lane computes every branch; each keeps the one [`face_info`] takes).
pub(crate) fn face_infos(
    positions: impl Attribute<3>,
    uvs: impl Attribute<2>,
    indices: &[u32],
    first: usize,
    out: &mut [FaceInfo],
) {
    /// The arguments, and the computation with lanes `L`.
    struct Infos<'a, P, U> {
        positions: P,
        uvs: U,
        indices: &'a [u32],
        first: usize,
        out: &'a mut [FaceInfo],
    }
    impl<P: Attribute<3>, U: Attribute<2>> Kernel for Infos<'_, P, U> {
        type Output = ();
        #[inline(always)]
        fn run<L: Lanes>(self) {
            let Infos {
                positions,
                uvs,
                indices,
                first,
                out,
            } = self;
            let mut blocks = out.chunks_exact_mut(LANES);
            let mut face = first;
            for block in &mut blocks {
                // Per lane: the three positions and the three uvs, component-major.
                let mut lanes = [[0.0f32; LANES]; 15];
                for l in 0..LANES {
                    let corner = &indices[(face + l) * 3..(face + l) * 3 + 3];
                    for (j, &i) in corner.iter().enumerate() {
                        let [x, y, z] = positions.at(i as usize);
                        let [u, v] = uvs.at(i as usize);
                        lanes[j * 3][l] = x;
                        lanes[j * 3 + 1][l] = y;
                        lanes[j * 3 + 2][l] = z;
                        lanes[9 + j * 2][l] = u;
                        lanes[10 + j * 2][l] = v;
                    }
                }
                let p: [Lanes3<L>; 3] = [
                    Lanes3::load(&lanes, 0),
                    Lanes3::load(&lanes, 3),
                    Lanes3::load(&lanes, 6),
                ];
                let degenerate = same(p[0], p[1]) | same(p[0], p[2]) | same(p[1], p[2]);
                let uv = |row: usize| L::new(lanes[row]);
                let (s1, t1) = (uv(11) - uv(9), uv(12) - uv(10));
                let (s2, t2) = (uv(13) - uv(9), uv(14) - uv(10));
                let (d1, d2) = (p[1] - p[0], p[2] - p[0]);
                let area = s1 * t2 - t1 * s2;
                let os = d1 * t2 - d2 * t1;
                let ot = d2 * s1 - d1 * s2;
                let preserving = area.simd_gt(L::splat(0.0));
                let usable =
                    area.abs().simd_gt(L::splat(f32::MIN_POSITIVE)) & os.finite() & ot.finite();
                let sign = preserving.bitselect(L::splat(1.0), L::splat(-1.0));
                let (tangent, os_magnitude) = unit_and_magnitude(os, area, sign);
                let (bitangent, ot_magnitude) = unit_and_magnitude(ot, area, sign);
                let kept = usable & !degenerate;
                let (tangent, bitangent) = (
                    tangent.kept(kept).to_arrays(),
                    bitangent.kept(kept).to_arrays(),
                );
                let [degenerate, preserving, usable, magnitudes] = [
                    degenerate.to_bitmask(),
                    preserving.to_bitmask(),
                    usable.to_bitmask(),
                    (os_magnitude & ot_magnitude).to_bitmask(),
                ];
                for (l, info) in block.iter_mut().enumerate() {
                    let bit = |mask: u32| mask >> l & 1 != 0;
                    let flags = if bit(degenerate) {
                        DEGENERATE | GROUP_WITH_ANY
                    } else {
                        let preserving = if bit(preserving) { PRESERVING } else { 0 };
                        let own = bit(usable) && bit(magnitudes);
                        preserving | if own { 0 } else { GROUP_WITH_ANY }
                    };
                    *info = FaceInfo {
                        os: [tangent[0][l], tangent[1][l], tangent[2][l]],
                        ot: [bitangent[0][l], bitangent[1][l], bitangent[2][l]],
                        flags,
                    };
                }
                face += LANES;
            }
            for (l, info) in blocks.into_remainder().iter_mut().enumerate() {
                *info = face_info(positions, uvs, indices, face + l);
            }
        }
    }
    lanes::run(Infos {
        positions,
        uvs,
        indices,
        first,
        out,
    });
}

/// The lanes where `a` and `b` are the same point.
#[inline(always)]
fn same<L: Lanes>(a: Lanes3<L>, b: Lanes3<L>) -> L {
    a.x.simd_eq(b.x) & a.y.simd_eq(b.y) & a.z.simd_eq(b.z)
}

/// `normalized(v)` times `sign` (zero where it has none), and the lanes where it has one and
/// `|v · unit / area|` is a normal float: the magnitude test of [`face_info`].
#[inline(always)]
fn unit_and_magnitude<L: Lanes>(v: Lanes3<L>, area: L, sign: L) -> (Lanes3<L>, L) {
    let (unit, some) = normalized_lanes(v);
    let magnitude = some
        & (v.dot(unit) / area.abs())
            .abs()
            .simd_gt(L::splat(f32::MIN_POSITIVE));
    ((unit * sign).kept(some), magnitude)
}

/// The welded vertex of each corner.
pub(super) fn welded_corners(indices: &[u32], welded: &[u32]) -> Vec<u32> {
    indices.iter().map(|&v| welded[v as usize]).collect()
}

/// Step 3 for face `face`: its neighbour across edges 0→1, 1→2 and 2→0 (or [`NO_NEIGHBOR`]).
/// `corners` are the welded corners, `adjacency` their vertex-to-corner adjacency, `infos` step
/// 2's output per face (its [`DEGENERATE`] flag).
/// A statement of the step for the unit tests, which hold the code that runs to it.
#[cfg(test)]
pub(crate) fn face_neighbors(
    corners: &[u32],
    infos: &[FaceInfo],
    adjacency: &Adjacency,
    face: usize,
) -> [u32; 3] {
    if infos[face].flags & DEGENERATE != 0 {
        return [NO_NEIGHBOR; 3];
    }
    [0, 1, 2].map(|k| edge_neighbor(corners, infos, adjacency, face, k))
}

/// Step 3 for edge `k` (from corner `k` to corner `k + 1`) of non-degenerate face `face`: the
/// lowest non-degenerate face with the reverse edge, when `face` is the lowest with this one.
fn edge_neighbor(
    corners: &[u32],
    infos: &[FaceInfo],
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
        if infos[g as usize].flags & DEGENERATE != 0 {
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

/// Rows longer than this take [`edge_neighbor`] per corner in [`row_links`] (its per-row
/// search is quadratic).
const SHORT_ROW: usize = 32;

/// What steps 3 and 5 read of the face of a slot (a corner in a welded vertex's row), gathered
/// once per slot.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct SlotFace {
    /// The welded vertices after and before the corner in its face; [`NO_NEIGHBOR`] twice for a
    /// degenerate face, which matches nothing (no vertex is [`NO_NEIGHBOR`]).
    pub ends: [u32; 2],
    /// The face's step 2 flags.
    pub flags: u32,
    /// Step 4: whether the face is orientation preserving.
    pub preserving: bool,
}

impl SlotFace {
    /// The [`SlotFace`] of corner `c`, from the welded `corners`, step 2's `infos` and step 4's
    /// `preserving`.
    #[inline]
    pub(crate) fn of(corners: &[u32], infos: &[FaceInfo], preserving: &[bool], c: u32) -> Self {
        let (g, j) = (c as usize / 3, c as usize % 3);
        let flags = infos[g].flags;
        let ends = if flags & DEGENERATE != 0 {
            [NO_NEIGHBOR; 2]
        } else {
            [corners[g * 3 + (j + 1) % 3], corners[g * 3 + (j + 2) % 3]]
        };
        SlotFace {
            ends,
            flags,
            preserving: preserving[g],
        }
    }
}

/// Step 3 from the vertex's side, as steps 4 and 5 use it: for each slot of welded vertex
/// `vertex`'s row, the slot in the same row of its face's neighbour across the edge leaving
/// the vertex (the face's corner `k` to `k + 1`), or [`NO_NEIGHBOR`]; written to `links`.
/// `slots` are the row's [`SlotFace`]s.
///
/// Every edge a -> b of a face has its corner at a, and a's row holds every face with a -> b
/// (the corner's next vertex is b) or b -> a (its previous vertex is b), lowest first; so the
/// row alone answers all the edges leaving its vertex, and the neighbour's corner at a is in
/// it.
pub(crate) fn row_links(
    corners: &[u32],
    infos: &[FaceInfo],
    adjacency: &Adjacency,
    vertex: usize,
    slots: &[SlotFace],
    links: &mut Vec<u32>,
) {
    let row = adjacency.corners_of(vertex);
    debug_assert_eq!(slots.len(), row.len());
    links.clear();
    if row.len() > SHORT_ROW {
        links.extend(row.iter().map(|&c| {
            let (face, k) = (c as usize / 3, c as usize % 3);
            if infos[face].flags & DEGENERATE != 0 {
                return NO_NEIGHBOR;
            }
            match edge_neighbor(corners, infos, adjacency, face, k) {
                NO_NEIGHBOR => NO_NEIGHBOR,
                g => slot_of(row, g * 3 + corner_at(corners, g, vertex as u32) as u32),
            }
        }));
        return;
    }
    for (e, &c) in row.iter().enumerate() {
        let b = slots[e].ends[0];
        let mut link = NO_NEIGHBOR;
        if b != NO_NEIGHBOR {
            // The first corner with a -> b exists (this one): its face must be this one.
            let lowest_ab = slots.iter().position(|f| f.ends[0] == b).unwrap_or(e);
            if lowest_ab == e || row[lowest_ab] / 3 == c / 3 {
                if let Some(lowest_ba) = slots.iter().position(|f| f.ends[1] == b) {
                    link = lowest_ba as u32;
                }
            }
        }
        links.push(link);
    }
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

/// Step 4 for face `face`: whether it is orientation preserving (see the module docs). The
/// neighbours a walk crosses are found as it goes ([`edge_neighbor`]): only faces without a
/// tangent of their own walk.
pub(crate) fn face_orientation(
    corners: &[u32],
    infos: &[FaceInfo],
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
                // Neighbours are never degenerate, so every face walked through has its own.
                let next = edge_neighbor(corners, infos, adjacency, current as usize, edge);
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
