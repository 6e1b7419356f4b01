//! The CPU reference of the `lengyel` algorithm: the specification every GPU result is checked
//! against. The shaders in `shaders/` perform the same operations in the same order.
//!
//! The algorithm, in four steps that the GPU backend mirrors one dispatch each. The CPU runs
//! steps 2 to 4 fused per vertex range (`compute`); the one-item functions named below state
//! each step and are compiled for the unit tests, which hold the fused code to them:
//!
//! 1. `face_record` (GPU: `face_frames.comp`): Lengyel's per-face frame. With
//!    `p = v2 - v1`, `q = v3 - v1`, `n = p × q`, `s1 = u2 - u1`, `t1 = v2 - v1`, `s2 = u3 - u1`,
//!    `t2 = v3 - v1` and `det = s1 t2 - s2 t1`:
//!    `t = (p t2 - q t1) / det` and `b = (q s1 - p s2) / det`. The face's *orientation* is
//!    `sign(dot(cross(n̄, t), b))`, where `n̄` is the sum of its three vertex normals: the glTF
//!    handedness `w` this face alone would give (from the numerators of `t` and `b`, scaled by
//!    powers of two, where `t · t` or `b · b` is outside `[2^-30, 2^30]`). A face is
//!    *degenerate* (orientation 0) when `det = 0`, its area is exactly zero, `t`/`b` are not
//!    finite, that triple product vanishes (its square at most `math::VANISHING` of the
//!    product of the three squared lengths: the frame is flat within 0.0009 degrees), or `n̄`
//!    has cancelled (shorter than 1/64).
//! 2. `resolve_orientation` (GPU: `resolve_orientation.comp`): a degenerate face takes the
//!    orientation of the first non-degenerate face around its first, then second, then third
//!    corner (adjacency order), else +1. Every face now has a `w`.
//! 3. `vertex_slots` (GPU: `vertex_frames.comp`): each vertex sums the raw `t` of its
//!    non-degenerate faces separately per orientation (a fixed gather order, no atomics). The
//!    weighting is Lengyel's: unnormalised `t`, so a face counts in proportion to its
//!    position-per-UV scale. Each sum is Gram-Schmidt orthogonalised against the unit vertex
//!    normal, `t' = normalize(T - N (N · T))`, the projection taken twice (a sum nearly along the
//!    normal leaves a first projection whose rounding error is large beside it, and the
//!    tangent would not be orthogonal to `N`), and takes its group's orientation as `w`.
//! 4. `assemble`: a vertex whose faces have both orientations (a mirror seam) is split: the
//!    `+1` group keeps the vertex, the `-1` group gets a new vertex appended after the originals.
//!    Every triangle's three corners therefore share `w`.
//!
//! Before step 1 every vertex normal is normalised ([`crate::normals::unit_normals`]); a zero-length one is
//! replaced by the normalised sum of its faces' `p × q`.
//!
//! **Fallback.** When a group has no usable tangent (only degenerate faces, an isolated vertex,
//! or `T - N (N · T)` vanishing, `math::VANISHING`), the tangent is Duff et al.'s branchless
//! orthonormal basis vector for `N` ("Building an Orthonormal Basis, Revisited", 2017):
//! finite, unit and orthogonal to `N`, with the group's `w`.

use crate::error::Result;
use crate::lanes::{self, Kernel, Lanes, Lanes3};
#[cfg(test)]
use crate::math::dot;
use crate::math::{fallback_tangent, VANISHING};
use crate::normals::{prepare, Prepared};
use crate::parallel::{count_both, count_where, map_indices};
use crate::tangents::{Stats, Tangents};
use crate::view::{Attribute, MeshView};
#[cfg(test)]
use crate::{math::max_abs, mesh::Adjacency};
#[cfg(test)]
use glam::Vec2;
use glam::Vec3;
use std::sync::atomic::{AtomicBool, Ordering::Relaxed};

/// Pass 3's output for one vertex: the frame of each orientation group. GPU twin: `VertexSlots`
/// in `shaders/vertex_frames.comp`. In each slot `w` is 0 when the group is absent, ±1 for a
/// computed tangent and ±2 when the fallback was used ([`assemble`] turns that into ±1).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub(crate) struct VertexSlots {
    /// The frame of the faces with orientation +1.
    pub plus: [f32; 4],
    /// The frame of the faces with orientation -1.
    pub minus: [f32; 4],
}

/// Step 2: every face's `w`: ±1 from its own frame, ±2 for a degenerate face that took a
/// neighbour's (or +2 when none has one). GPU twin: `shaders/resolve_orientation.comp`.
/// A statement of the step for the unit tests, which hold the code that runs to it.
#[cfg(test)]
pub(crate) fn resolve_orientation(
    records: &[FaceRecord],
    indices: &[u32],
    adjacency: &Adjacency,
    face: usize,
) -> f32 {
    let own = records[face].orientation;
    if own != 0.0 {
        return own;
    }
    for k in 0..3 {
        let vertex = indices[face * 3 + k] as usize;
        for &corner in adjacency.corners_of(vertex) {
            let neighbour = records[corner as usize / 3].orientation;
            if neighbour != 0.0 {
                return 2.0 * neighbour;
            }
        }
    }
    2.0
}

/// Gram-Schmidt of the summed tangent against the unit normal, with the fallback. The sum is
/// scaled to a largest component of 1 first (tiny faces give sums near 1e-22).
/// Returns `[x, y, z, w]` with `|w| = 2` when the fallback was used.
#[cfg(test)]
fn orthonormal_tangent(n: Vec3, sum: Vec3, w: f32) -> [f32; 4] {
    let scale = max_abs(sum);
    if sum.is_finite() && scale > 0.0 {
        let s = sum / scale;
        // Twice: a sum nearly along the normal leaves a first projection whose rounding error
        // is large beside it; the second takes that out.
        let once = s - n * dot(n, s);
        let projected = once - n * dot(n, once);
        let length_squared = dot(projected, projected);
        if length_squared > dot(s, s) * VANISHING {
            let t = projected / length_squared.sqrt();
            return [t.x, t.y, t.z, w];
        }
    }
    let t = fallback_tangent(n);
    [t.x, t.y, t.z, 2.0 * w]
}

/// Vertices per call of [`orthonormal_lanes`].
const LANES: usize = 8;

/// [`orthonormal_tangent`] for `LANES` vertices at once (the xyz of each `sums` item, `w` for
/// all): the same IEEE operations in the same order, lane by lane, so the same bits; a lane
/// whose scalar code would take the fallback takes it after.
#[inline(always)]
fn orthonormal_lanes<L: Lanes>(
    normals: &[[f32; 3]; LANES],
    sums: &[[f32; 4]; LANES],
    w: f32,
) -> [[f32; 4]; LANES] {
    let n = Lanes3::<L>::gather(normals);
    let sum = Lanes3::<L>::gather(&sums.map(|s| [s[0], s[1], s[2]]));
    // Only lanes with a finite sum are kept, so `max`'s treatment of NaN does not matter.
    let scale = sum.max_abs();
    let s = sum / scale;
    let projected = s.in_plane(n).in_plane(n);
    let length_squared = projected.dot(projected);
    let usable = sum.finite()
        & scale.simd_gt(L::splat(0.0))
        & length_squared.simd_gt(s.dot(s) * L::splat(VANISHING));
    let t = (projected / length_squared.sqrt()).to_arrays();
    let usable = usable.to_bitmask();
    std::array::from_fn(|l| {
        if usable & (1 << l) != 0 {
            [t[0][l], t[1][l], t[2][l], w]
        } else {
            let t = fallback_tangent(Vec3::from(normals[l]));
            [t.x, t.y, t.z, 2.0 * w]
        }
    })
}

/// Step 3 for vertex `vertex`.
/// A statement of the step for the unit tests, which hold the code that runs to it.
#[cfg(test)]
pub(crate) fn vertex_slots(
    normals: &[[f32; 3]],
    records: &[FaceRecord],
    orientations: &[f32],
    adjacency: &Adjacency,
    vertex: usize,
) -> VertexSlots {
    let mut sums = OrientedSums::default();
    for &corner in adjacency.corners_of(vertex) {
        sums.add(records, orientations, corner as usize / 3);
    }
    sums.slots(Vec3::from(normals[vertex]))
}

/// The sums of step 3 for one vertex: its faces' tangents by orientation, in corner order.
#[cfg(test)]
#[derive(Debug, Clone, Copy, Default)]
struct OrientedSums {
    plus: Vec3,
    minus: Vec3,
    has_plus: bool,
    has_minus: bool,
}

#[cfg(test)]
impl OrientedSums {
    fn add(&mut self, records: &[FaceRecord], orientations: &[f32], face: usize) {
        let t = Vec3::from(records[face].t);
        if orientations[face] > 0.0 {
            self.has_plus = true;
            self.plus += t;
        } else {
            self.has_minus = true;
            self.minus += t;
        }
    }

    fn slots(self, n: Vec3) -> VertexSlots {
        kept_slots(
            self.has_plus,
            self.has_minus,
            || orthonormal_tangent(n, self.plus, 1.0),
            || orthonormal_tangent(n, self.minus, -1.0),
        )
    }
}

/// The slots of a vertex with faces of orientation +1 (`has_plus`) and -1 (`has_minus`), from
/// the frames of its two sums, each asked for only when the vertex has that group.
fn kept_slots(
    has_plus: bool,
    has_minus: bool,
    plus: impl FnOnce() -> [f32; 4],
    minus: impl FnOnce() -> [f32; 4],
) -> VertexSlots {
    // An isolated vertex: one +1 group with the fallback frame.
    let has_plus = has_plus || !has_minus;
    VertexSlots {
        plus: if has_plus { plus() } else { [0.0; 4] },
        minus: if has_minus { minus() } else { [0.0; 4] },
    }
}

/// Where a vertex's [`VertexSlots`] go in step 4: the vertex keeps the `+1` frame (the `-1`
/// frame when it has no `+1` faces); the second value is the `-1` frame of a split vertex when
/// it has both.
fn placed(slots: VertexSlots) -> ([f32; 4], Option<[f32; 4]>) {
    if slots.plus[3] != 0.0 {
        (
            slots.plus,
            Some(slots.minus).filter(|minus| minus[3] != 0.0),
        )
    } else {
        (slots.minus, None)
    }
}

/// Turns a slot's `w` of ±2 (the fallback frame) into ±1; true when it was the fallback.
fn settle(tangent: &mut [f32; 4]) -> bool {
    let fallback = tangent[3].abs() == 2.0;
    if fallback {
        tangent[3] *= 0.5;
    }
    fallback
}

/// What the fused steps 3 and 4 find in one vertex range.
struct RangeResult {
    /// Whether each vertex of the range has the fallback frame.
    fallback: Vec<bool>,
    /// The split vertices of the range, in vertex order: input vertex and `-1` frame.
    splits: Vec<(u32, [f32; 4])>,
}

/// Steps 3 and 4's per-vertex part without an adjacency: each vertex range (one per worker
/// thread) scans all corners in order and adds those of its own vertices, which is each row's
/// order, so the sums are [`vertex_slots`]'s; then each vertex's frame goes straight to its
/// place in the output ([`placed`]). The `+1` sums are kept in the output array itself, `w`
/// marking a group that has faces. Returns the tangents of the input vertices and each range's
/// fallback flags and splits.
fn vertex_tangents(
    indices: &[u32],
    normals: &[[f32; 3]],
    records: &[FaceRecord],
) -> (Vec<[f32; 4]>, Vec<RangeResult>) {
    let vertex_count = normals.len();
    let bounds = crate::parallel::part_bounds(vertex_count, crate::parallel::parts(indices.len()));
    let mut tangents = vec![[0.0f32; 4]; vertex_count];
    let ranges = crate::parallel::for_each_part(&mut tangents, &bounds, |part, tangents| {
        let first = bounds[part];
        // Fresh zeroed pages are written before they are read ([`crate::parallel::write_zeros`]);
        // the -1 sums exist only once the range meets a -1 face.
        crate::parallel::write_zeros(tangents);
        let mut minus: Vec<[f32; 4]> = Vec::new();
        for (corner, &v) in indices.iter().enumerate() {
            let Some(i) = (v as usize)
                .checked_sub(first)
                .filter(|&i| i < tangents.len())
            else {
                continue;
            };
            let record = &records[corner / 3];
            let sum = if record.orientation > 0.0 {
                &mut tangents[i]
            } else {
                if minus.is_empty() {
                    minus.resize(tangents.len(), [0.0; 4]);
                }
                &mut minus[i]
            };
            let total = Vec3::new(sum[0], sum[1], sum[2]) + Vec3::from(record.t);
            *sum = [total.x, total.y, total.z, 1.0];
        }
        range_frames(tangents, &minus, normals, first)
    });
    (tangents, ranges)
}

/// Each vertex's frame of a range ([`vertex_tangents`]) from its sums: the `+1` sums in
/// `tangents` (replaced by the vertex's own frame), the `-1` sums in `minus` (empty when the
/// range has no `-1` face); `normals` of the whole mesh, the range starting at vertex `first`.
fn range_frames(
    tangents: &mut [[f32; 4]],
    minus: &[[f32; 4]],
    normals: &[[f32; 3]],
    first: usize,
) -> RangeResult {
    /// The arguments, and the computation with lanes `L`.
    struct Frames<'a> {
        tangents: &'a mut [[f32; 4]],
        minus: &'a [[f32; 4]],
        normals: &'a [[f32; 3]],
        first: usize,
    }
    impl Kernel for Frames<'_> {
        type Output = RangeResult;
        #[inline(always)]
        fn run<L: Lanes>(self) -> RangeResult {
            let Frames {
                tangents,
                minus,
                normals,
                first,
            } = self;
            let mut result = RangeResult {
                fallback: Vec::with_capacity(tangents.len()),
                splits: Vec::new(),
            };
            // `OrientedSums::slots` of each vertex, LANES vertices at a time: both frames are
            // computed in lanes for every vertex (the -1 frame once the range has -1 faces) and
            // each vertex keeps those its sums call for.
            for (lane_block, tangents) in tangents.chunks_mut(LANES).enumerate() {
                let start = lane_block * LANES;
                // The block's items of a per-vertex array (zeros past a short last block).
                let lanes = |items: &[[f32; 4]]| -> [[f32; 4]; LANES] {
                    std::array::from_fn(|l| items.get(l).copied().unwrap_or_default())
                };
                let normal_lanes: [[f32; 3]; LANES] = std::array::from_fn(|l| {
                    normals.get(first + start + l).copied().unwrap_or_default()
                });
                let plus = orthonormal_lanes::<L>(&normal_lanes, &lanes(tangents), 1.0);
                let (minus_sums, minus_frames) = if minus.is_empty() {
                    ([[0.0; 4]; LANES], [[0.0; 4]; LANES])
                } else {
                    let sums = lanes(&minus[start..]);
                    (sums, orthonormal_lanes::<L>(&normal_lanes, &sums, -1.0))
                };
                for (l, tangent) in tangents.iter_mut().enumerate() {
                    let slots = kept_slots(
                        tangent[3] != 0.0,
                        minus_sums[l][3] != 0.0,
                        || plus[l],
                        || minus_frames[l],
                    );
                    let (own, split) = placed(slots);
                    *tangent = own;
                    result.fallback.push(settle(tangent));
                    if let Some(split) = split {
                        result.splits.push(((first + start + l) as u32, split));
                    }
                }
            }
            result
        }
    }
    lanes::run(Frames {
        tangents,
        minus,
        normals,
        first,
    })
}

/// Step 4: splits mirror-seam vertices and builds the output buffers from the per-face
/// orientations and per-vertex slots (from either backend; shared so both split alike).
/// A statement of the step for the unit tests, which hold the code that runs to it.
#[cfg(test)]
pub(crate) fn assemble(indices: &[u32], orientations: &[f32], slots: &[VertexSlots]) -> Tangents {
    let vertex_count = slots.len();
    let mut tangents = Vec::with_capacity(vertex_count);
    let mut source: Vec<u32> = (0..vertex_count as u32).collect();
    let mut minus_vertex = vec![u32::MAX; vertex_count];
    let mut split = Vec::new();
    for (v, slot) in slots.iter().enumerate() {
        let (own, minus) = placed(*slot);
        tangents.push(own);
        if let Some(minus) = minus {
            minus_vertex[v] = (vertex_count + split.len()) as u32;
            split.push(minus);
            source.push(v as u32);
        }
    }
    let split_vertices = split.len();
    tangents.extend(split);
    let fallback: Vec<bool> = tangents.iter_mut().map(settle).collect();
    let fallback_vertices = fallback.iter().filter(|&&f| f).count();
    let new_indices = map_indices(indices.len(), |corner| {
        let v = indices[corner];
        let replacement = minus_vertex[v as usize];
        if orientations[corner / 3] < 0.0 && replacement != u32::MAX {
            replacement
        } else {
            v
        }
    });
    Tangents {
        morph_targets: Vec::new(),
        stats: Stats {
            triangles: indices.len() / 3,
            vertices_in: vertex_count,
            vertices_out: tangents.len(),
            split_vertices,
            degenerate_faces: orientations.iter().filter(|o| o.abs() == 2.0).count(),
            mirrored_faces: orientations.iter().filter(|&&o| o < 0.0).count(),
            fallback_vertices,
        },
        tangents,
        indices: new_indices,
        source,
        fallback,
    }
}

/// Lengyel's method as the library runs it: the CPU twin, its memory and output bounds, and
/// its GPU passes (`shaders/face_frames.comp` to `assemble_indices.comp`).
pub(crate) static DESCRIPTOR: crate::algorithm::Descriptor = crate::algorithm::Descriptor {
    name: "lengyel",
    summary: "Lengyel's method: summed face tangents, split at mirror seams",
    // Face records, output indices, the adjacency when some normal is zero; normals, the -1
    // sums, output vertices, their sources and flags, split lookup, offsets.
    working_bytes: (48, 72),
    // A seam splits a vertex in two.
    extra_vertices: (1, 0),
    // Two cores against one in the benchmark: at 10k triangles faster in 16 of 24 cells
    // measured (calls of about 0.5 ms, ties and losses within the noise), at 100k in 11 of 12.
    parallel_from_corners: 0,
    compute: |mesh, context| compute(mesh, context),
    #[cfg(feature = "gpu")]
    gpu: gpu_recipe::RECIPE,
};

#[cfg(feature = "gpu")]
mod gpu_recipe {
    use crate::gpu::{Items, Pass, Recipe, Step};

    /// Face frames, the orientation of each face's corners, the vertex sums per side, and the
    /// assembly of split vertices and indices.
    pub(super) const RECIPE: Recipe = Recipe {
        first_stage: "adjacency",
        steps: &[
            Step::Stage("face_frames"),
            Step::Pass(Pass::FaceFrames, Items::Faces, 0),
            Step::Stage("resolve_orientation"),
            Step::Pass(Pass::ResolveOrientation, Items::Faces, 0),
            Step::Stage("vertex_frames"),
            Step::Pass(Pass::VertexFrames, Items::Vertices, 0),
            Step::Stage("assemble"),
            Step::Scan(1),
            Step::Pass(Pass::AssembleVertices, Items::Vertices, 0),
        ],
        last: (Pass::AssembleIndices, Items::Corners),
        face_words: 8,
        corner_limit: u64::MAX,
        piece_key: None,
    };
}

/// Runs steps 1-4 on the CPU (rayon across faces and vertices; the result does not depend on the
/// thread count). `context` names the mesh in errors.
pub(crate) fn compute<'a>(mesh: impl Into<MeshView<'a>>, context: &str) -> Result<Tangents> {
    let mesh = mesh.into();
    let prepared = prepare(mesh, context)?;
    Ok(compute_prepared(mesh, &prepared))
}

/// Step 2 for the degenerate faces without an adjacency: for each vertex of a degenerate face,
/// the orientation of its first corner on a non-degenerate face, which is what
/// [`resolve_orientation`] finds in the vertex's adjacency row; each vertex range (one per
/// worker thread) scans all corners in order for its own vertices. Patches the records.
fn resolve_degenerate(records: &mut [FaceRecord], indices: &[u32], vertex_count: usize) {
    let degenerate: Vec<usize> = (0..records.len())
        .filter(|&f| records[f].orientation == 0.0)
        .collect();
    // Per vertex: 0 when no degenerate face touches it, NaN until a non-degenerate corner is
    // found, then that face's orientation.
    let mut first = vec![0.0f32; vertex_count];
    for &face in &degenerate {
        for &v in &indices[face * 3..face * 3 + 3] {
            first[v as usize] = f32::NAN;
        }
    }
    let bounds = crate::parallel::part_bounds(vertex_count, crate::parallel::parts(indices.len()));
    let records_read = &*records;
    crate::parallel::for_each_part(&mut first, &bounds, |part, first| {
        let start = bounds[part];
        for (corner, &v) in indices.iter().enumerate() {
            let Some(slot) = (v as usize)
                .checked_sub(start)
                .and_then(|i| first.get_mut(i))
            else {
                continue;
            };
            if slot.is_nan() {
                let orientation = records_read[corner / 3].orientation;
                if orientation != 0.0 {
                    *slot = orientation;
                }
            }
        }
    });
    for face in degenerate {
        let corners = &indices[face * 3..face * 3 + 3];
        let found = corners
            .iter()
            .map(|&v| first[v as usize])
            .find(|o| !o.is_nan());
        records[face].orientation = 2.0 * found.unwrap_or(1.0);
    }
}

/// Steps 1-4 for an already prepared, validated mesh: [`face_record`], step 2 for the
/// degenerate faces only, then [`vertex_slots`] and [`assemble`] fused into one pass over each
/// vertex range with no adjacency (see `vertex_tangents`); the same bits as the steps one after
/// the other (`tests/reference.rs` checks).
pub(crate) fn compute_prepared<'a>(mesh: impl Into<MeshView<'a>>, prepared: &Prepared) -> Tangents {
    let mesh = mesh.into();
    match mesh.packed() {
        Some((positions, uvs)) => compute_with(&mesh, positions, uvs, prepared),
        None => compute_with(&mesh, mesh.positions, mesh.uvs, prepared),
    }
}

/// [`compute_prepared`], reading positions and uvs through `positions` and `uvs` (the mesh's
/// own).
fn compute_with(
    mesh: &MeshView,
    positions: impl Attribute<3>,
    uvs: impl Attribute<2>,
    prepared: &Prepared,
) -> Tangents {
    let indices = mesh.indices;
    let some_degenerate = AtomicBool::new(false);
    let mut records: Vec<FaceRecord> = map_indices(mesh.triangle_count(), |f| {
        let record = face_record(positions, uvs, &prepared.normals, indices, f);
        if record.orientation == 0.0 {
            some_degenerate.store(true, Relaxed);
        }
        record
    });
    if some_degenerate.into_inner() {
        resolve_degenerate(&mut records, indices, mesh.vertex_count());
    }
    // Step 2 gave each degenerate face an orientation of +-2.
    let (degenerate_faces, mirrored_faces) = count_both(
        records.len(),
        |f| records[f].orientation.abs() == 2.0,
        |f| records[f].orientation < 0.0,
    );
    let (mut tangents, ranges) = vertex_tangents(indices, &prepared.normals, &records);
    let vertex_count = tangents.len();
    // Room for the split vertices at once (pushing them one by one would double the arrays).
    let splits: usize = ranges.iter().map(|range| range.splits.len()).sum();
    tangents.reserve_exact(splits);
    let mut fallback = Vec::with_capacity(vertex_count + splits);
    for range in &ranges {
        fallback.extend_from_slice(&range.fallback);
    }
    let mut source: Vec<u32> = Vec::with_capacity(vertex_count + splits);
    source.extend(0..vertex_count as u32);
    let mut minus_vertex = Vec::new();
    for range in &ranges {
        for &(v, mut minus) in &range.splits {
            if minus_vertex.is_empty() {
                minus_vertex = vec![u32::MAX; vertex_count];
            }
            minus_vertex[v as usize] = tangents.len() as u32;
            fallback.push(settle(&mut minus));
            tangents.push(minus);
            source.push(v);
        }
    }
    // The input indices, with a split vertex's copy at the corners of its -1 faces.
    let mut new_indices = vec![0u32; indices.len()];
    let patch = |(part, (out, input)): (usize, (&mut [u32], &[u32]))| {
        out.copy_from_slice(input);
        if minus_vertex.is_empty() {
            return;
        }
        let first_face = part * CHUNK / 3;
        for (face, corners) in out.chunks_exact_mut(3).enumerate() {
            if records[first_face + face].orientation < 0.0 {
                for v in corners {
                    let copy = minus_vertex[*v as usize];
                    if copy != u32::MAX {
                        *v = copy;
                    }
                }
            }
        }
    };
    const CHUNK: usize = 3 << 14;
    #[cfg(feature = "parallel")]
    if crate::parallel::workers_allowed() {
        use rayon::prelude::*;
        new_indices
            .par_chunks_mut(CHUNK)
            .zip(indices.par_chunks(CHUNK))
            .enumerate()
            .for_each(patch);
    } else {
        new_indices
            .chunks_mut(CHUNK)
            .zip(indices.chunks(CHUNK))
            .enumerate()
            .for_each(patch);
    }
    #[cfg(not(feature = "parallel"))]
    new_indices
        .chunks_mut(CHUNK)
        .zip(indices.chunks(CHUNK))
        .enumerate()
        .for_each(patch);
    Tangents {
        morph_targets: Vec::new(),
        stats: Stats {
            triangles: records.len(),
            vertices_in: vertex_count,
            vertices_out: tangents.len(),
            split_vertices: tangents.len() - vertex_count,
            degenerate_faces,
            mirrored_faces,
            fallback_vertices: count_where(&fallback, |&f| f),
        },
        tangents,
        indices: new_indices,
        source,
        fallback,
    }
}

mod faces;
#[cfg(test)]
mod tests;

#[cfg(test)]
use faces::face_frame;
pub use faces::vertex_tangent_space_matrix;
pub(crate) use faces::{face_record, FaceRecord};
