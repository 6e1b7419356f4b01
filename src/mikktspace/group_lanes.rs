//! The vector kernels of step 5, eight slots or groups at a time in [`Lanes`]: the same IEEE
//! operations in the same order as the scalar functions they stand for, lane by lane.

use super::faces::SlotFace;
use super::frames::{CornerFrame, ARC_COSINE_COEFFICIENTS, CANCELLED, STEADY};
use super::groups::{OneGroup, SlotVectors, Topology};
use super::{FALLBACK, GROUP_WITH_ANY};
use crate::lanes::{self, Kernel, Lanes, Lanes3};
use crate::math::{fallback_tangent, normalized_lanes, NORMALIZE_MAX, NORMALIZE_MIN, VANISHING};
use crate::view::Attribute;
use glam::{Vec3, Vec4};

/// Lanes of [`slot_vectors_batch`].
const LANES: usize = 8;

/// One block of [`LANES`] slots' inputs, component-major (so that each lane vector is one
/// load): the normal, os, ot, the edges to the previous and next corner, and whether the face
/// is ordinary (1) or groups with any (0).
type SlotLanes = [[f32; LANES]; 16];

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
    /// The arguments, and the computation with lanes `L`.
    struct Batch<'a, P> {
        positions: P,
        indices: &'a [u32],
        topology: &'a Topology<'a>,
        vertices: std::ops::Range<usize>,
        out: &'a mut Vec<SlotVectors>,
        faces: &'a mut Vec<SlotFace>,
    }
    impl<P: Attribute<3>> Kernel for Batch<'_, P> {
        type Output = ();
        #[inline(always)]
        fn run<L: Lanes>(self) {
            let Batch {
                positions,
                indices,
                topology,
                vertices,
                out,
                faces,
            } = self;
            let adjacency = topology.adjacency;
            let first = adjacency.offsets[vertices.start] as usize;
            let count = adjacency.offsets[vertices.end] as usize - first;
            let base = out.len();
            out.resize(base + count, SlotVectors::default());
            faces.reserve(count);
            let mut blocks = out[base..].chunks_mut(LANES);
            // Lanes past the last slot keep what the block before left there: computed and dropped.
            let mut lanes: SlotLanes = [[0.0; LANES]; 16];
            let mut filled = 0;
            for vertex in vertices {
                let n = topology.normals[vertex];
                // The row's own position: most corners' (all, when nothing welded), read once.
                let own = Vec3::from(positions.at(vertex));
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
                    let p1 = if corner[k] as usize == vertex {
                        own
                    } else {
                        position(k)
                    };
                    let e1 = position((k + 2) % 3) - p1;
                    let e2 = position((k + 1) % 3) - p1;
                    let ordinary = if info.flags & GROUP_WITH_ANY == 0 {
                        1.0
                    } else {
                        0.0
                    };
                    let record = [
                        n[0], n[1], n[2], info.os[0], info.os[1], info.os[2], info.ot[0],
                        info.ot[1], info.ot[2], e1.x, e1.y, e1.z, e2.x, e2.y, e2.z, ordinary,
                    ];
                    for (component, value) in record.into_iter().enumerate() {
                        lanes[component][filled] = value;
                    }
                    filled += 1;
                    if filled == LANES {
                        let block = blocks.next().expect("a block per eight slots");
                        slot_vectors_of_lanes::<L>(&lanes, block);
                        filled = 0;
                    }
                }
            }
            if let Some(block) = blocks.next() {
                slot_vectors_of_lanes::<L>(&lanes, block);
            }
        }
    }
    lanes::run(Batch {
        positions,
        indices,
        topology,
        vertices,
        out,
        faces,
    });
}

/// The [`SlotVectors`] of one block of lanes, for as many slots as `out` holds.
#[inline(always)]
fn slot_vectors_of_lanes<L: Lanes>(lanes: &SlotLanes, out: &mut [SlotVectors]) {
    let zero = L::splat(0.0);
    let vanishing = L::splat(VANISHING);
    let n = Lanes3::<L>::load(lanes, 0);
    let (projected, tangent) = projection(n, Lanes3::load(lanes, 3));
    let (_, bitangent) = projection(n, Lanes3::load(lanes, 6));
    // corner_contribution: `corner_cosine`, then arc_cosine.
    let (e1, e2) = (Lanes3::load(lanes, 9), Lanes3::load(lanes, 12));
    let (p1, p2) = (e1.in_plane(n), e2.in_plane(n));
    let (p1p1, p2p2) = (p1.dot(p1), p2.dot(p2));
    let vanished = p1p1.simd_le(e1.dot(e1) * vanishing) | p2p2.simd_le(e2.dot(e2) * vanishing);
    let product = p1p1 * p2p2;
    let short = product.simd_ge(L::splat(NORMALIZE_MIN)) & product.simd_le(L::splat(NORMALIZE_MAX));
    let cos = p1.dot(p2) * (L::splat(1.0) / product.sqrt());
    let cos = if short.all() {
        cos
    } else {
        short.bitselect(cos, unit_or_same(p1).dot(unit_or_same(p2)))
    };
    let cos = vanished.bitselect(zero, cos);
    let cos = cos
        .is_nan()
        .bitselect(zero, cos.max(L::splat(-1.0)).min(L::splat(1.0)));
    let a = cos.abs();
    const A: [f32; 8] = ARC_COSINE_COEFFICIENTS;
    let mut p = L::splat(A[7]);
    for k in (0..7).rev() {
        p = p * a + L::splat(A[k]);
    }
    let r = (L::splat(1.0) - a).sqrt() * p;
    let angle = cos
        .simd_lt(zero)
        .bitselect(L::splat(std::f32::consts::PI) - r, r);
    let ordinary = L::new(lanes[15]).simd_gt(zero);
    let weighted = (projected * angle).kept(ordinary);
    let angle = ordinary.bitselect(angle, zero).to_array();
    let (t, b, w) = (
        tangent.to_arrays(),
        bitangent.to_arrays(),
        weighted.to_arrays(),
    );
    for (l, slot) in out.iter_mut().enumerate() {
        *slot = SlotVectors {
            tangent: Vec3::new(t[0][l], t[1][l], t[2][l]),
            bitangent: Vec3::new(b[0][l], b[1][l], b[2][l]),
            contribution: Vec4::new(w[0][l], w[1][l], w[2][l], angle[l]),
        };
    }
}

/// `v - n (n · v)` normalised as `normalized` does, zero where it vanishes, and that as
/// `steady_direction` gives it: zero where it is not steady.
#[inline(always)]
fn projection<L: Lanes>(n: Lanes3<L>, v: Lanes3<L>) -> (Lanes3<L>, Lanes3<L>) {
    let p = v.in_plane(n);
    let (unit, usable) = normalized_lanes(p);
    let (pp, vv) = (p.dot(p), v.dot(v));
    let kept = usable & pp.simd_gt(vv * L::splat(VANISHING));
    let steady = usable & pp.simd_gt(vv * L::splat(STEADY));
    (unit.kept(kept), unit.kept(steady))
}

/// `p` normalised where it can be, else `p` itself.
#[inline(always)]
fn unit_or_same<L: Lanes>(p: Lanes3<L>) -> Lanes3<L> {
    let (unit, usable) = normalized_lanes(p);
    Lanes3::select(usable, unit, p)
}

/// [`OneGroup::frame`] of each `(vertex, group)` in `groups` (vertex normal `normals[vertex]`),
/// eight at a time: the same IEEE operations as [`final_tangent`] lane by lane, the fallback
/// taken where it gives none. Written over the groups' entries as `(vertex, frame)`.
pub(super) fn one_group_frames(
    normals: &[[f32; 3]],
    groups: &[(usize, OneGroup)],
    out: &mut Vec<(usize, CornerFrame)>,
) {
    /// The arguments, and the computation with lanes `L`.
    struct Frames<'a> {
        normals: &'a [[f32; 3]],
        groups: &'a [(usize, OneGroup)],
        out: &'a mut Vec<(usize, CornerFrame)>,
    }
    impl Kernel for Frames<'_> {
        type Output = ();
        #[inline(always)]
        fn run<L: Lanes>(self) {
            let Frames {
                normals,
                groups,
                out,
            } = self;
            out.clear();
            let mut blocks = groups.chunks_exact(LANES);
            for block in &mut blocks {
                let n = Lanes3::<L>::gather(&std::array::from_fn(|l| normals[block[l].0]));
                let t =
                    Lanes3::<L>::gather(&std::array::from_fn(|l| block[l].1.sum.truncate().into()));
                let angles = L::new(std::array::from_fn(|l| block[l].1.sum.w));
                let scale = t.max_abs();
                let summed = t.finite()
                    & scale.simd_gt(L::splat(0.0))
                    & scale.simd_gt(L::splat(CANCELLED) * angles);
                let s = t / scale;
                let projected = s.in_plane(n);
                let off_normal = projected
                    .dot(projected)
                    .simd_gt(s.dot(s) * L::splat(VANISHING));
                // `normalized(projected)`.
                let (unit, unit_scaled) = normalized_lanes(projected);
                let unit = unit.to_arrays();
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
    }
    lanes::run(Frames {
        normals,
        groups,
        out,
    });
}
