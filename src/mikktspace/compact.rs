//! The welded path run as the indexed one. When step 1 welds vertices (an unindexed mesh, or
//! copies a file keeps apart for other attributes), each welded vertex becomes one vertex of a
//! compact mesh, steps 2-6 run on that mesh (its topology is the welded one and nothing is left
//! to weld, so steps 5 and 6 run fused per block), and the output is expanded back to the input
//! vertices. Every member of a welded vertex has its representative's position, UV and normal
//! bits (checked; a `-0.0` the weld took as `0.0` keeps the welded rows instead), so every step
//! reads the bits it reads on the welded rows, and the result is theirs: what the GPU passes,
//! which run the welded rows, compute.

use super::Weld;
use crate::math::fallback_tangent;
use crate::math::normalized;
use crate::mesh::Adjacency;
use crate::normals::{isolated_unit_normal, unit_normal};
use crate::parallel::{count_where, map_indices};
use crate::tangents::{Stats, Tangents};
use crate::view::{Attribute, MeshView, Strided, Uvs};
use glam::Vec3;

/// One vertex per welded vertex, in the order of their representatives (the lowest member).
pub(super) struct Compact {
    pub(super) positions: Vec<[f32; 3]>,
    /// v-up.
    pub(super) uvs: Vec<[f32; 2]>,
    /// The representatives' input normals (what the weld and the exact tests read).
    input_normals: Vec<[f32; 3]>,
    /// The representatives' unit normals (over the input adjacency, as on the welded rows).
    pub(super) unit: Vec<[f32; 3]>,
    /// Each corner's compact vertex.
    pub(super) indices: Vec<u32>,
}

impl Compact {
    /// The compact mesh of `mesh` (its normals given) welded as `weld`; `None` unless every
    /// member has its representative's position, UV and input normal bits (`same_bits`, from
    /// the weld, which read them). `adjacency` builds the input vertices' adjacency, called
    /// only when a representative's input normal has to be repaired (over its faces).
    pub(super) fn of(
        mesh: &MeshView,
        positions: impl Attribute<3>,
        uvs: impl Attribute<2>,
        adjacency: impl FnOnce() -> Adjacency,
        weld: &Weld,
    ) -> Option<Compact> {
        let input = mesh.normals?;
        if !weld.same_bits {
            return None;
        }
        let representatives = &weld.firsts;
        let indices = map_indices(mesh.indices.len(), |c| weld.class[mesh.indices[c] as usize]);
        let of = |f: &(dyn Fn(usize) -> [f32; 3] + Sync)| -> Vec<[f32; 3]> {
            map_indices(representatives.len(), |k| f(representatives[k] as usize))
        };
        // `unit_normal`'s answer where the input needs no repair; NaN (no unit vector has it)
        // marks the few that do, repaired over their faces below.
        let mut unit =
            of(&|v| normalized(Vec3::from(input.get(v))).map_or([f32::NAN; 3], |n| n.to_array()));
        let to_repair: Vec<usize> = (0..unit.len()).filter(|&k| unit[k][0].is_nan()).collect();
        if !to_repair.is_empty() {
            // Built here, not inside the parallel map below: a worker waiting for the
            // adjacency's own parallel build may take up another part of that map.
            let adjacency = adjacency();
            let repaired = map_indices(to_repair.len(), |i| {
                unit_normal(
                    mesh,
                    input,
                    &adjacency,
                    representatives[to_repair[i]] as usize,
                )
            });
            for (&k, n) in to_repair.iter().zip(repaired) {
                unit[k] = n;
            }
        }
        Some(Compact {
            positions: of(&|v| positions.at(v)),
            uvs: map_indices(representatives.len(), |k| {
                uvs.at(representatives[k] as usize)
            }),
            input_normals: of(&|v| input.get(v)),
            unit,
            indices,
        })
    }

    /// The compact mesh as a view (v-up uvs, the representatives' input normals).
    pub(super) fn view(&self) -> MeshView<'_> {
        MeshView {
            positions: Strided::from_slice(&self.positions),
            uvs: Uvs::v_up(Strided::from_slice(&self.uvs)),
            normals: Some(Strided::from_slice(&self.input_normals)),
            indices: &self.indices,
        }
    }

    /// The compact mesh's output `out` as that of `mesh` (its normals given): step 6's rule on
    /// the input vertices, a compact output vertex standing for its group (corners of one input
    /// vertex in one group share an output vertex, the vertex itself for the group of its first
    /// corner; each further group adds a vertex after the originals, in vertex order, then order
    /// of first corner). One pass over the corners in order finds each vertex's first corner;
    /// the few corners in a further group are then numbered in that order.
    pub(super) fn expand(&self, out: Tangents, mesh: &MeshView) -> Tangents {
        const UNSEEN: u32 = u32::MAX;
        let vertex_count = mesh.vertex_count();
        let mut tangents = vec![[0.0f32; 4]; vertex_count];
        let mut fallback = vec![false; vertex_count];
        let mut indices = vec![0u32; self.indices.len()];
        // Each vertex's output source, holding the group of its first corner until the end.
        let mut source: Vec<u32> = vec![UNSEEN; vertex_count];
        // (input vertex, corner, group) of each corner in a further group of its vertex.
        let mut further: Vec<(u32, u32, u32)> = Vec::new();
        for (c, (&v, &group)) in mesh.indices.iter().zip(&out.indices).enumerate() {
            let first = &mut source[v as usize];
            if *first == UNSEEN {
                *first = group;
                tangents[v as usize] = out.tangents[group as usize];
                fallback[v as usize] = out.fallback[group as usize];
            } else if *first != group {
                further.push((v, c as u32, group));
                continue;
            }
            indices[c] = v;
        }
        // Vertex order, then corner order (`further` is in corner order).
        further.sort_by_key(|&(v, c, _)| (v, c));
        // (compact output vertex, input vertex) of each further group.
        let mut extras: Vec<(u32, u32)> = Vec::new();
        for vertex_corners in further.chunk_by(|a, b| a.0 == b.0) {
            let start = extras.len();
            for &(v, c, group) in vertex_corners {
                let k = match extras[start..].iter().position(|&(g, _)| g == group) {
                    Some(k) => start + k,
                    None => {
                        extras.push((group, v));
                        extras.len() - 1
                    }
                };
                indices[c as usize] = (vertex_count + k) as u32;
            }
        }
        for (v, first) in source.iter_mut().enumerate() {
            if *first == UNSEEN {
                // An isolated vertex: its unit normal is its input normal's (or +Z).
                let n = mesh.normals.map_or(Vec3::Z, |input| {
                    Vec3::from(isolated_unit_normal(input.get(v)))
                });
                let t = fallback_tangent(n);
                tangents[v] = [t.x, t.y, t.z, 1.0];
                fallback[v] = true;
            }
            *first = v as u32;
        }
        tangents.reserve_exact(extras.len());
        fallback.reserve_exact(extras.len());
        source.reserve_exact(extras.len());
        for &(group, v) in &extras {
            tangents.push(out.tangents[group as usize]);
            fallback.push(out.fallback[group as usize]);
            source.push(v);
        }
        let fallback_vertices = count_where(&fallback, |&f| f);
        Tangents {
            morph_targets: Vec::new(),
            stats: Stats {
                vertices_in: vertex_count,
                vertices_out: tangents.len(),
                split_vertices: tangents.len() - vertex_count,
                fallback_vertices,
                ..out.stats
            },
            tangents,
            indices,
            source,
            fallback,
        }
    }
}
