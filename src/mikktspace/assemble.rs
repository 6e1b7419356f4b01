//! Step 6: one output vertex per group of each input vertex, and the index buffer over them.

use super::faces::{FaceInfo, SlotFace};
use super::frames::CornerFrame;
use super::groups::{GroupScratch, OneGroup, SlotVectors};
use super::{DEGENERATE, FALLBACK, GROUP_ID, GROUP_WITH_ANY, W_NEGATIVE};
use crate::math::fallback_tangent;
use crate::mesh::Adjacency;
use crate::parallel::{count_both, count_where, for_each_part, map_indices, part_bounds, parts};
use crate::tangents::{Stats, Tangents};
use crate::view::MeshView;
use glam::Vec3;

/// What one worker reuses from one block of vertices to the next in steps 5 and 6.
#[derive(Default)]
pub(super) struct BlockScratch {
    pub(super) groups: GroupScratch,
    pub(super) vectors: Vec<SlotVectors>,
    /// The block's slots' faces.
    pub(super) faces: Vec<SlotFace>,
    /// The block's vertices with [`OneGroup`] and their group.
    pub(super) one_group: Vec<(usize, OneGroup)>,
    /// The frame of each of them.
    pub(super) one_frame: Vec<(usize, CornerFrame)>,
    /// The block's frames ([`FramesOf::PerBlock`]).
    pub(super) frames: Vec<CornerFrame>,
}

/// Step 5 for a block of vertices: `fill(vertices, frames, scratch)` writes the frames of
/// the slots of their rows (see [`FramesOf::PerBlock`]).
pub(super) trait FillBlock:
    Fn(std::ops::Range<usize>, &mut [CornerFrame], &mut BlockScratch) + Sync
{
}
impl<F: Fn(std::ops::Range<usize>, &mut [CornerFrame], &mut BlockScratch) + Sync> FillBlock for F {}

/// Where [`assemble`] finds a block's corner frames.
#[derive(Clone, Copy)]
pub(super) enum FramesOf<'a> {
    /// Every welded row's frames, in slot order.
    Computed(&'a [CornerFrame]),
    /// Nothing was welded (each vertex is its own welded vertex): each block of vertices
    /// computes its own rows' frames (`fill(vertices, frames, scratch)`, one per slot of the
    /// block's rows, but for the vertices of one group summed whole, which it lists in the
    /// scratch's `one_frame` instead), so steps 5 and 6 run in one pass over the block, without
    /// an array of every slot's frame.
    PerBlock(&'a (dyn FillBlock + 'a)),
}

/// Step 6: output vertices per (input vertex, group), the new index buffer and the statistics.
/// `frames_of` gives the corner frames in the order of `welded_adjacency`'s slots (as
/// `vertex_groups` writes them), `adjacency` that of the input vertices.
///
/// Blocks of input vertices run in parallel: each numbers its extra output vertices from zero
/// (`EXTRA` marks such a number in the index buffer), and once every block's count is known
/// the marked corners get their final numbers, so the output is the same as one pass in vertex
/// order.
#[allow(clippy::too_many_arguments)]
pub(super) fn assemble(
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
                FramesOf::Computed(all) => {
                    scratch.one_frame.clear();
                    (all, 0)
                }
                FramesOf::PerBlock(fill) => {
                    let rows = welded_adjacency.offsets[vertices.start] as usize
                        ..welded_adjacency.offsets[vertices.end] as usize;
                    // Every slot's frame is written by `fill`.
                    block_frames.resize(rows.len(), <CornerFrame as bytemuck::Zeroable>::zeroed());
                    fill(vertices, &mut block_frames[..rows.len()], scratch);
                    (&block_frames[..rows.len()], rows.start)
                }
            };
            // The block's vertices of one group summed whole ([`FramesOf::PerBlock`]), in
            // vertex order.
            let mut one_frame = scratch.one_frame.iter().peekable();
            for (i, (tangent, is_fallback)) in
                tangents.iter_mut().zip(fallback.iter_mut()).enumerate()
            {
                let v = b * BLOCK + i;
                let list = adjacency.corners_of(v);
                let one_frame = one_frame.next_if(|g| g.0 == v).map(|g| g.1);
                if list.is_empty() {
                    let t = fallback_tangent(Vec3::from(normals[v]));
                    *tangent = [t.x, t.y, t.z, 1.0];
                    *is_fallback = true;
                    continue;
                }
                if let Some(frame) = one_frame {
                    // Nothing welded, so the vertex's row is its welded row: every corner is
                    // in the one group, whose first corner makes the vertex's own output.
                    *tangent = finish(&frame);
                    *is_fallback = frame.group & FALLBACK != 0;
                    for &c in list {
                        corner_outputs[c as usize].store(v as u32, Relaxed);
                    }
                    continue;
                }
                distinct.clear();
                // A group word names the slot of its first corner in the welded row (degenerate
                // corners: GROUP_ID, one vertex per w); when the vertex is its welded
                // vertex's only member that corner is found at once, as `mikk_assemble.comp` does,
                // else by a search of the vertex's earlier groups.
                let welded_list = welded_adjacency.corners_of(welded[v] as usize);
                let alone = welded[v] as usize == v && welded_list.len() == list.len();
                let welded_row = welded_adjacency.offsets[welded[v] as usize] as usize;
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
                    // Degenerate corners share an output by their whole group word (w too).
                    let earlier = if id == GROUP_ID {
                        distinct
                            .iter()
                            .find(|(group, _)| *group == frame.group)
                            .map(|&(_, out)| out)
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
                    corner_outputs[c as usize].store(out, Relaxed);
                }
            }
            scratch.frames = block_frames;
            extras
        };
    let extras: Vec<Vec<([f32; 4], bool, u32)>> = if crate::parallel::workers_allowed() {
        #[cfg(feature = "parallel")]
        {
            use rayon::prelude::*;
            tangents
                .par_chunks_mut(BLOCK)
                .zip(fallback.par_chunks_mut(BLOCK))
                .enumerate()
                .map_init(BlockScratch::default, block)
                .collect()
        }
        #[cfg(not(feature = "parallel"))]
        unreachable!("workers are allowed only with the parallel feature")
    } else {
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
    // The corner outputs become the index buffer in place (the same words, one allocation),
    // the extra vertices' numbers made final where marked.
    let mut indices: Vec<u32> = corner_outputs
        .into_iter()
        .map(AtomicU32::into_inner)
        .collect();
    if extra_count > 0 {
        let bounds = part_bounds(indices.len(), parts(indices.len()));
        for_each_part(&mut indices, &bounds, |part, outs| {
            let first = bounds[part];
            for (c, out) in (first..).zip(outs) {
                if *out & EXTRA != 0 {
                    *out = first_extra[mesh.indices[c] as usize / BLOCK] + (*out & !EXTRA);
                }
            }
        });
    }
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
