//! Morph-target tangents: for a target that moves positions (and normals), the tangents of the
//! fully morphed mesh (weight 1), as displacements of the base's tangents, on the base's vertex
//! split (one index buffer for all targets, as glTF requires).
//!
//! The morphed mesh is computed whole, by either algorithm and either backend. Each output
//! vertex of the base then takes the morphed tangent at its first corner (in index order): the
//! morphed mesh's split may differ from the base's where a target changes which faces are
//! mirrored (a fold), and the base's split wins there; such vertices are counted. glTF cannot
//! displace w, so a vertex whose handedness the target flips keeps the base's w (counted too).

use crate::tangents::Tangents;
use crate::Mesh;

/// A target's tangents on the base's split.
#[derive(Debug, Clone, PartialEq)]
pub struct TargetTangents {
    /// The TANGENT displacement of each base output vertex: the morphed tangent's xyz minus the
    /// base's (zero for a vertex no triangle uses).
    pub displacements: Vec<[f32; 3]>,
    /// Base output vertices whose corners the morphed mesh gives different tangents.
    pub split_disagreements: usize,
    /// Base output vertices whose morphed w differs from the base's.
    pub handedness_changes: usize,
}

/// The mesh `base` becomes at weight 1 of a target with these displacements (one per input
/// vertex). Without normal displacements the base's normals are kept, unless `normals_derived`
/// (the base's normals were computed from its positions, not read): then the morphed mesh has
/// none and the algorithms derive them from the morphed positions.
pub fn morphed_mesh(
    base: &Mesh,
    positions: &[[f32; 3]],
    normals: Option<&[[f32; 3]]>,
    normals_derived: bool,
) -> Mesh {
    let add = |a: &[[f32; 3]], b: &[[f32; 3]]| -> Vec<[f32; 3]> {
        a.iter()
            .zip(b)
            .map(|(a, b)| [a[0] + b[0], a[1] + b[1], a[2] + b[2]])
            .collect()
    };
    let morphed_normals = match (&base.normals, normals) {
        (Some(base), Some(displacements)) => Some(add(base, displacements)),
        (Some(base), None) if !normals_derived => Some(base.clone()),
        _ => None,
    };
    Mesh {
        positions: add(&base.positions, positions),
        uvs: base.uvs.clone(),
        normals: morphed_normals,
        indices: base.indices.clone(),
    }
}

/// What an engine draws at `weight` of one target: the mesh with positions (and normals) moved
/// by `weight` times the target's displacements, and each output vertex's tangent moved by
/// `weight` times its TANGENT displacement and renormalised, w kept.
pub fn blended(
    base_mesh: &Mesh,
    base: &Tangents,
    positions: &[[f32; 3]],
    normals: Option<&[[f32; 3]]>,
    tangents: &[[f32; 3]],
    weight: f32,
) -> (Mesh, Tangents) {
    let scaled =
        |d: &[[f32; 3]]| -> Vec<[f32; 3]> { d.iter().map(|v| v.map(|x| x * weight)).collect() };
    let normals = normals.map(scaled);
    let mesh = morphed_mesh(base_mesh, &scaled(positions), normals.as_deref(), false);
    let mut moved = base.clone();
    for (t, d) in moved.tangents.iter_mut().zip(tangents) {
        let v = glam::Vec3::new(
            t[0] + weight * d[0],
            t[1] + weight * d[1],
            t[2] + weight * d[2],
        );
        let v = v
            .try_normalize()
            .unwrap_or(glam::Vec3::new(t[0], t[1], t[2]));
        *t = [v.x, v.y, v.z, t[3]];
    }
    (mesh, moved)
}

/// The target's tangents on the base's split, from the base's and the morphed mesh's results
/// (see the module docs).
pub fn displacements(base: &Tangents, morphed: &Tangents) -> TargetTangents {
    displacements_of(
        (&base.indices, &base.tangents),
        (&morphed.indices, &morphed.tangents),
    )
}

/// [`displacements`] from plain buffers, the (indices, tangents) of the base and of the morphed
/// mesh: what an engine reads back from two GPU recordings (the base's buffers and the
/// displaced ones) gives the CPU's bits.
pub(crate) fn displacements_of(
    (base_indices, base_tangents): (&[u32], &[[f32; 4]]),
    (morphed_indices, morphed_tangents): (&[u32], &[[f32; 4]]),
) -> TargetTangents {
    assert_eq!(
        base_indices.len(),
        morphed_indices.len(),
        "the morphed mesh has the base's triangles"
    );
    let count = base_tangents.len();
    let mut first = vec![u32::MAX; count];
    let mut disagrees = vec![false; count];
    let morphed_at = |corner: usize| morphed_tangents[morphed_indices[corner] as usize];
    for (corner, &vertex) in base_indices.iter().enumerate() {
        let v = vertex as usize;
        if first[v] == u32::MAX {
            first[v] = corner as u32;
        } else if morphed_at(first[v] as usize) != morphed_at(corner) {
            disagrees[v] = true;
        }
    }
    let mut handedness_changes = 0;
    let displacements = (0..count)
        .map(|v| {
            if first[v] == u32::MAX {
                return [0.0; 3];
            }
            let target = morphed_at(first[v] as usize);
            let own = base_tangents[v];
            handedness_changes += usize::from(target[3] != own[3]);
            [target[0] - own[0], target[1] - own[1], target[2] - own[2]]
        })
        .collect();
    TargetTangents {
        displacements,
        split_disagreements: disagrees.iter().filter(|&&d| d).count(),
        handedness_changes,
    }
}
