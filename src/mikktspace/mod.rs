//! The CPU twin of the `mikktspace` algorithm: MikkTSpace's rules (Morten Mikkelsen's reference
//! C code, as ported by the `bevy_mikktspace` crate) restated as independent per-face and
//! per-vertex steps, so that the GPU backend runs the same steps as compute passes and every
//! step gives the same result on both. Tangents match what normal-map bakers (Blender,
//! Substance, xNormal, Marmoset, Unity) use.
//!
//! The steps, each in its own file (GPU pass in parentheses). Where the CPU runs a step batched
//! or per row, the one-item function that states it is compiled for the unit tests, which hold
//! the code that runs to it:
//!
//! 1. `weld.rs`, `weld` (GPU: `weld_insert`, `weld_resolve`): vertices with identical position,
//!    input normal and UV bits (`-0.0` taken as `0.0`; a vertex with a zero normal, which the
//!    math repairs over its own faces, welds with none) are one *welded* vertex, named by its
//!    lowest index: MikkTSpace compares what its
//!    callbacks return, so nothing else a file stores (a second UV set, colours, skin weights)
//!    keeps copies apart, and normals one bit apart do. The topology below is that of welded vertices (`Adjacency` over the welded index
//!    buffer).
//! 2. `faces.rs`, [`face_info`] (GPU: `mikk_faces`): a face is *degenerate* when two of its corners
//!    share a position; it takes no part in the math. Otherwise, with `d1 = p2 - p1`,
//!    `d2 = p3 - p1` and UV edges `(s1, t1)`, `(s2, t2)`: `area = s1 t2 - t1 s2`, the face is *orientation
//!    preserving* when `area > 0` and its tangent is `os = sign(area) * normalize(t2 d1 - t1 d2)`.
//!    A face with `|area|` or the tangent/bitangent magnitudes at most `f32::MIN_POSITIVE` *groups
//!    with any* (MikkTSpace's `GROUP_WITH_ANY`): it contributes nothing and joins whichever group
//!    reaches it.
//! 3. `faces.rs`, `face_neighbors` (GPU: `mikk_neighbors`): across each edge `a → b`, the neighbour
//!    is the lowest face with the edge `b → a`, provided this face is the lowest with `a → b` (so
//!    the relation is symmetric, and on manifold edges it is MikkTSpace's pairing). The CPU keeps
//!    no array of them: step 5 reads them from each vertex's row (`row_links`), step 4 finds the
//!    few it walks through as it goes.
//! 4. `faces.rs`, `face_orientation` (GPU: `mikk_orientation`): a group-with-any face takes the
//!    orientation of the lowest-numbered ordinary face reached by walking around each of its
//!    corners through group-with-any faces; with none, it is orientation preserving.
//! 5. `groups.rs`, `vertex_groups` (GPU: `mikk_groups`, one welded vertex each): the faces around
//!    the vertex form *groups*: connected through shared edges, with equal orientation. Each
//!    group's tangent is `normalize(Σ angle · normalize(os - n (n · os)))` over its ordinary faces,
//!    where `angle` is the corner angle measured in the tangent plane of the vertex normal `n`; `w`
//!    is +1 for orientation-preserving groups, -1 otherwise. As in MikkTSpace's *sub-groups*, a
//!    face whose projected tangent or bitangent points opposite to this corner's face's is left
//!    out of this corner's sum. MikkTSpace's test (`dot > -1` between unit vectors) turns on the
//!    last bit of a division or square root, which Vulkan lets a device round its own way; tbn
//!    reads it from exact operations instead (`frames::opposite`: squared cosine of at least
//!    `1 - 2^-22` between projections made of additions, subtractions, multiplications and
//!    powers of two from the unnormalised face vectors and the input normal), so that every
//!    conformant device decides alike. It is tested only in groups of at most `EXACT_LIMIT` (64) members
//!    whose directions do not all lie on one side of their sum). A sum below `CANCELLED` (1e-4) of
//!    its summed angles is noise and takes the fallback. A degenerate face's corner copies the
//!    tangent of the first ordinary corner of its welded vertex, in a group of its own, and all
//!    three corners of the face take one w: the orientation of the first ordinary face found at
//!    its first, second or third corner (+1 with none), so the corners of every triangle share w.
//! 6. `assemble.rs`, `assemble` (GPU: `mikk_assemble_count`, `mikk_assemble`): corners of one input
//!    vertex that belong to one group share an output vertex; each further group of the vertex adds
//!    a vertex after the `V` originals (vertex order, then order of first corner).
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
//! onto the tangent plane, and corner angles use `arc_cosine` (a polynomial, so that the GPU
//! computes the same bits).

use crate::error::{Error, MeshProblem, Result};
use crate::mesh::Adjacency;
use crate::normals::{smooth_normals, unit_normals_over};
use crate::parallel::{fill_blocks, map_indices};
use crate::tangents::Tangents;
use crate::view::{Attribute, MeshView, Strided};
use std::borrow::Cow;

mod assemble;
mod compact;
mod faces;
mod frames;
mod group_lanes;
mod groups;
#[cfg(test)]
mod tests;
mod weld;

use assemble::{assemble, BlockScratch, FramesOf};
use compact::Compact;
pub use faces::{face_info, FaceInfo};
use faces::{face_infos, face_orientation, welded_corners};
use frames::CornerFrame;
use group_lanes::{one_group_frames, slot_vectors_batch};
use groups::{groups_of, Topology};
pub(crate) use weld::{weld, weld_beside, Weld, WeldNormals};

/// Face flag: the UV area is positive (MikkTSpace's `ORIENT_PRESERVING`).
pub(crate) const PRESERVING: u32 = 1;
/// Face flag: no usable tangent of its own; joins any group (`GROUP_WITH_ANY`).
pub const GROUP_WITH_ANY: u32 = 2;
/// Face flag: two corners share a position; excluded from everything.
pub const DEGENERATE: u32 = 4;
/// "No neighbour across this edge".
pub(crate) const NO_NEIGHBOR: u32 = u32::MAX;
/// Bits of [`CornerFrame::group`] that name the group (the welded-adjacency slot of its root).
pub(crate) const GROUP_ID: u32 = 0x3FFF_FFFF;
/// [`CornerFrame::group`] bit: `w = -1`.
pub(crate) const W_NEGATIVE: u32 = 1 << 30;
/// [`CornerFrame::group`] bit: the tangent is the fallback.
pub(crate) const FALLBACK: u32 = 1 << 31;

/// MikkTSpace as the library runs it: the CPU twin, its memory and output bounds, and its
/// GPU passes (`shaders/mikk_*.comp`, `weld_*.comp`).
pub(crate) static DESCRIPTOR: crate::algorithm::Descriptor = crate::algorithm::Descriptor {
    name: "mikktspace",
    summary: "MikkTSpace's rules: what Blender, Substance, xNormal, Marmoset and Unity bake with",
    // Adjacency (twice when vertices weld), face infos, neighbours, orientation, corner frames
    // (only when vertices weld, so an upper bound), the assembly's corner outputs, output
    // indices; per vertex offsets, normals, the weld's numbering (its table, up to 20 bytes,
    // is gone before the compact mesh is made), the compact mesh's vertices and their output,
    // the output vertices.
    working_bytes: (152, 96),
    // Each corner can start a group of its own.
    extra_vertices: (0, 1),
    // The global pool of two workers over the calling thread, four meshes, medians: 1.17-1.56
    // at 5k and 10k triangles, 0.96-1.27 at 20k and 30k, 0.90-1.02 at 45k, 0.73-0.97 at 70k,
    // 0.67-0.84 at 100k.
    parallel_from_corners: 1 << 17,
    compute: |mesh, context| compute(mesh, context),
    #[cfg(feature = "gpu")]
    gpu: gpu_recipe::RECIPE,
};

#[cfg(feature = "gpu")]
mod gpu_recipe {
    use crate::gpu::{Items, Pass, Recipe, Step};

    /// The weld (keys by input position, normal and UV bits) and a second adjacency over welded
    /// vertices, then the faces, their neighbours, the orientation, the groups and the assembly.
    pub(super) const RECIPE: Recipe = Recipe {
        first_stage: "adjacency_and_weld",
        steps: &[
            Step::Pass(Pass::WeldInsert, Items::Vertices, 0),
            Step::Pass(Pass::WeldResolve, Items::Vertices, 0),
            Step::Pass(Pass::CountCorners, Items::Corners, 2),
            Step::Scan(2),
            Step::Pass(Pass::ScatterCorners, Items::Corners, 2),
            Step::Pass(Pass::SortNormals, Items::Vertices, 2),
            Step::Stage("faces_and_neighbors"),
            Step::Pass(Pass::MikkFaces, Items::Faces, 0),
            Step::Pass(Pass::MikkNeighbors, Items::Faces, 0),
            Step::Stage("orientation"),
            Step::Pass(Pass::MikkOrientation, Items::Faces, 0),
            Step::Stage("groups"),
            Step::Pass(Pass::MikkGroups, Items::Vertices, 0),
            Step::Stage("assemble"),
            Step::Pass(Pass::MikkAssembleCount, Items::Vertices, 0),
            Step::Scan(1),
        ],
        last: (Pass::MikkAssemble, Items::Vertices),
        face_words: 29,
        corner_limit: super::GROUP_ID as u64,
        piece_key: Some(super::piece_keys),
    };
}

/// The weld key of each vertex as the GPU passes weld (the input normals the GPU is given,
/// smooth ones when the mesh has none): vertices with one key are one vertex.
#[cfg(feature = "gpu")]
fn piece_keys(mesh: &crate::Mesh) -> Vec<u32> {
    let input = crate::normals::input_normals(mesh);
    let view = MeshView {
        normals: Some(Strided::from_slice(&input)),
        ..MeshView::from(mesh)
    };
    let adjacency = Adjacency::build(&mesh.indices, mesh.vertex_count());
    let normals = unit_normals_over(view, &adjacency);
    let weld_normals = WeldNormals {
        input: view.normals,
        unit: &normals,
    };
    weld(view.positions, weld_normals, view.uvs).welded()
}

/// Validates the mesh and runs steps 1-6 on the CPU (rayon across faces and vertices; the
/// result does not depend on the thread count). `context` names the mesh in errors.
pub(crate) fn compute<'a>(mesh: impl Into<MeshView<'a>>, context: &str) -> Result<Tangents> {
    let mesh = mesh.into();
    crate::tangents::validate(&mesh, context)?;
    // A mesh without normals is given smooth ones, as the GPU backend uploads them: they are
    // its input normals, welded on bit for bit.
    let smooth;
    let input = match mesh.normals {
        Some(input) => input,
        None => {
            smooth = smooth_normals(mesh.positions, mesh.indices);
            Strided::from_slice(&smooth)
        }
    };
    let mesh = &MeshView {
        normals: Some(input),
        ..mesh
    };
    match mesh.packed() {
        Some((positions, uvs)) => compute_with(mesh, input, positions, uvs, context),
        None => compute_with(mesh, input, mesh.positions, mesh.uvs, context),
    }
}

/// [`compute`], reading positions, uvs and input normals through `positions`, `uvs` and
/// `input` (the mesh's own).
fn compute_with(
    mesh: &MeshView,
    input: Strided<3>,
    positions: impl Attribute<3>,
    uvs: impl Attribute<2>,
    context: &str,
) -> Result<Tangents> {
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
    // The mesh has input normals, so they are what the weld compares (`WeldNormals::at`).
    // Most files have nothing to weld: their adjacency, unit normals and face infos are the
    // ones steps 2-6 use, made while the weld runs where it can run beside them.
    let normals_and_infos = |adjacency: Adjacency| {
        let normals = unit_normals_over(*mesh, &adjacency);
        (normals, infos_of(mesh.indices, positions, uvs), adjacency)
    };
    let unwelded = || {
        normals_and_infos(Adjacency::build_in_one_part(
            mesh.indices,
            mesh.vertex_count(),
        ))
    };
    let (weld, early) = weld_beside(positions, input, uvs, unwelded);
    let vertex_adjacency = || Adjacency::build(mesh.indices, mesh.vertex_count());
    if !weld.nothing_welded() {
        // Welded vertices whose members all have their representative's bits: steps 2-6 on
        // the compact mesh, whose topology is the welded one, with nothing left to weld. Unit
        // normals are made for its vertices only, and the input adjacency only to repair one.
        if let Some(compact) = Compact::of(mesh, positions, uvs, vertex_adjacency, &weld) {
            let view = compact.view();
            let adjacency = Adjacency::build(&compact.indices, compact.positions.len());
            let identity: Vec<u32> = (0..compact.positions.len() as u32).collect();
            let (positions, uvs) = (&compact.positions[..], &compact.uvs[..]);
            let out = steps_2_to_6(
                &view,
                positions,
                &compact.unit,
                &adjacency,
                &identity,
                infos_of(&compact.indices, positions, uvs),
            );
            return Ok(compact.expand(out, mesh));
        }
    }
    let (normals, infos, vertex_adjacency) =
        early.unwrap_or_else(|| normals_and_infos(vertex_adjacency()));
    Ok(steps_2_to_6(
        mesh,
        positions,
        &normals,
        &vertex_adjacency,
        &weld.welded(),
        infos,
    ))
}

/// Step 2's face infos of the faces `indices` make (in parallel with the `parallel` feature).
fn infos_of(
    indices: &[u32],
    positions: impl Attribute<3>,
    uvs: impl Attribute<2>,
) -> Vec<FaceInfo> {
    fill_blocks(indices.len() / 3, 4096, |first, infos| {
        face_infos(positions, uvs, indices, first, infos)
    })
}

/// Steps 2-6 of a mesh whose step 1 gave `welded`, with unit `normals` over `vertex_adjacency`
/// and its face `infos` ([`infos_of`]).
fn steps_2_to_6(
    mesh: &MeshView,
    positions: impl Attribute<3>,
    normals: &[[f32; 3]],
    vertex_adjacency: &Adjacency,
    welded: &[u32],
    infos: Vec<FaceInfo>,
) -> Tangents {
    // Most files are already welded: then the welded topology is the input's.
    let nothing_welded = welded.iter().enumerate().all(|(v, &w)| w as usize == v);
    let (corners, adjacency) = if nothing_welded {
        (Cow::Borrowed(mesh.indices), Cow::Borrowed(vertex_adjacency))
    } else {
        let corners = welded_corners(mesh.indices, welded);
        let adjacency = Adjacency::build(&corners, mesh.vertex_count());
        (Cow::Owned(corners), Cow::Owned(adjacency))
    };
    let preserving: Vec<bool> = map_indices(mesh.triangle_count(), |f| {
        face_orientation(&corners, &infos, &adjacency, f)
    });
    let topology = Topology {
        normals,
        corners: &corners,
        adjacency: &adjacency,
        infos: &infos,
        preserving: &preserving,
        mesh: *mesh,
    };
    let offsets = &adjacency.offsets;
    // Step 5 for a range of welded vertices: the frames of their rows' slots, but for the
    // vertices of one group summed whole, listed with their frame in the scratch's `one_frame`
    // instead.
    let frames_of_rows = |vertex_range: std::ops::Range<usize>,
                          frames: &mut [CornerFrame],
                          scratch: &mut BlockScratch| {
        let BlockScratch {
            groups,
            vectors,
            faces,
            one_group,
            one_frame,
            ..
        } = scratch;
        vectors.clear();
        faces.clear();
        slot_vectors_batch(
            positions,
            mesh.indices,
            &topology,
            vertex_range.clone(),
            vectors,
            faces,
        );
        let first = offsets[vertex_range.start] as usize;
        let row =
            |vertex: usize| offsets[vertex] as usize - first..offsets[vertex + 1] as usize - first;
        one_group.clear();
        for vertex in vertex_range {
            let slots = row(vertex);
            let frames = &mut frames[slots.clone()];
            let (vectors, faces) = (&vectors[slots.clone()], &faces[slots]);
            if let Some(group) = groups_of(&topology, vertex, vectors, faces, groups, frames, true)
            {
                one_group.push((vertex, group));
            }
        }
        one_group_frames(normals, one_group, one_frame);
    };
    let slot_frames;
    let frames_of = if nothing_welded {
        FramesOf::PerBlock(&frames_of_rows)
    } else {
        slot_frames = fill_rows(offsets, |vertices, frames, scratch: &mut BlockScratch| {
            let first = offsets[vertices.start] as usize;
            frames_of_rows(vertices, frames, scratch);
            for &(vertex, frame) in &scratch.one_frame {
                let row = offsets[vertex] as usize - first..offsets[vertex + 1] as usize - first;
                frames[row].fill(frame);
            }
        });
        FramesOf::Computed(&slot_frames)
    };
    assemble(
        mesh,
        normals,
        vertex_adjacency,
        welded,
        &adjacency,
        frames_of,
        &infos,
        &preserving,
    )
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
    if blocks.len() > 1 && crate::parallel::workers_allowed() {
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
