//! Vertex normals as the math uses them: the mesh's own or angle-weighted smooth ones
//! ([`input_normals`]), normalised and repaired where they cannot be ([`unit_normals`]). Both
//! algorithms and the GPU's `sort_normals` pass start from these.

use crate::error::Result;
use crate::math::{cross, normalized};
use crate::mesh::{Adjacency, Mesh};
use crate::parallel::map_indices;
use crate::view::validate;
use crate::view::{Attribute, MeshView, Strided};
use glam::Vec3;
use std::sync::atomic::{AtomicBool, Ordering::Relaxed};

/// Angle-weighted vertex normals (Thürmer and Wüthrich 1998): each triangle adds its unit normal
/// times the corner angle at the vertex. Vertices are the ones the indices name, so callers that
/// want normals smooth across UV seams pass position indices. Vertices with no usable face get
/// +Z; the result is always unit length.
pub fn smooth_normals(positions: impl Attribute<3>, indices: &[u32]) -> Vec<[f32; 3]> {
    let mut sums = vec![Vec3::ZERO; positions.count()];
    for tri in indices.chunks_exact(3) {
        let p = [0, 1, 2].map(|k| Vec3::from(positions.at(tri[k] as usize)));
        let face_normal = (p[1] - p[0]).cross(p[2] - p[0]).normalize_or_zero();
        if face_normal == Vec3::ZERO {
            continue;
        }
        for k in 0..3 {
            let e1 = (p[(k + 1) % 3] - p[k]).normalize_or_zero();
            let e2 = (p[(k + 2) % 3] - p[k]).normalize_or_zero();
            let angle = e1.dot(e2).clamp(-1.0, 1.0).acos();
            sums[tri[k] as usize] += face_normal * angle;
        }
    }
    sums.into_iter()
        .map(|n| n.try_normalize().unwrap_or(Vec3::Z).to_array())
        .collect()
}

/// The normals the math starts from: the mesh's own, or angle-weighted smooth normals when it has
/// none. This is what the GPU backend uploads.
pub fn input_normals(mesh: &Mesh) -> std::borrow::Cow<'_, [[f32; 3]]> {
    match &mesh.normals {
        Some(normals) => std::borrow::Cow::Borrowed(normals),
        None => std::borrow::Cow::Owned(smooth_normals(&mesh.positions[..], &mesh.indices)),
    }
}

/// `f(v, n)` for every vertex `v` and its [`input_normals`] `n` of a borrowed mesh, in vertex
/// order (in parallel with the `parallel` feature); packed normals are read by plain indexing.
fn map_input_normals<T: Send>(
    mesh: &MeshView,
    f: impl Fn(usize, [f32; 3]) -> T + Sync + Send,
) -> Vec<T> {
    let count = mesh.vertex_count();
    match mesh.normals {
        Some(normals) => match normals.as_slice() {
            Some(packed) => map_indices(count, |v| f(v, packed[v])),
            None => map_indices(count, |v| f(v, normals.get(v))),
        },
        None => {
            let smooth = smooth_normals(mesh.positions, mesh.indices);
            map_indices(count, |v| f(v, smooth[v]))
        }
    }
}

/// Step 0 for vertex `vertex` whose input normal is `input` (GPU: `sort_normals.comp`): the
/// input normalised; a zero or non-finite one is replaced by the normalised sum of the
/// unnormalised normals `p × q` of its faces, in adjacency order, and by +Z when that is zero too.
fn repaired_normal(
    positions: impl Attribute<3>,
    indices: &[u32],
    input: [f32; 3],
    adjacency: &Adjacency,
    vertex: usize,
) -> [f32; 3] {
    if let Some(n) = normalized(Vec3::from(input)) {
        return n.to_array();
    }
    let mut sum = Vec3::ZERO;
    for &corner in adjacency.corners_of(vertex) {
        let face = corner as usize / 3;
        let p = [0, 1, 2].map(|k| Vec3::from(positions.at(indices[face * 3 + k] as usize)));
        sum += cross(p[1] - p[0], p[2] - p[0]);
    }
    normalized(sum).unwrap_or(Vec3::Z).to_array()
}

/// [`repaired_normal`] of a vertex in no face (its faces' sum is zero): its input normalised,
/// else +Z.
pub(crate) fn isolated_unit_normal(input: [f32; 3]) -> [f32; 3] {
    normalized(Vec3::from(input)).unwrap_or(Vec3::Z).to_array()
}

/// The unit normal of vertex `v` of `mesh` whose input normals are `input`, over `adjacency`:
/// [`unit_normals_over`]'s for that vertex.
pub(crate) fn unit_normal(
    mesh: &MeshView,
    input: Strided<3>,
    adjacency: &Adjacency,
    v: usize,
) -> [f32; 3] {
    repaired_normal(mesh.positions, mesh.indices, input.get(v), adjacency, v)
}

/// [`unit_normals`] over a given vertex adjacency.
pub(crate) fn unit_normals_over<'a>(
    mesh: impl Into<MeshView<'a>>,
    adjacency: &Adjacency,
) -> Vec<[f32; 3]> {
    let mesh = mesh.into();
    map_input_normals(&mesh, |v, input| {
        repaired_normal(mesh.positions, mesh.indices, input, adjacency, v)
    })
}

/// Everything a backend needs besides the mesh itself: its unit normals.
#[derive(Debug, Clone)]
pub(crate) struct Prepared {
    /// Unit vertex normals ([`unit_normals`]).
    pub(crate) normals: Vec<[f32; 3]>,
}

/// Validates the mesh and computes its unit normals ([`unit_normals`]).
pub(crate) fn prepare<'a>(mesh: impl Into<MeshView<'a>>, context: &str) -> Result<Prepared> {
    let mesh = mesh.into();
    validate(&mesh, context)?;
    Ok(Prepared {
        normals: unit_normals(mesh),
    })
}

/// The unit normal the math uses at every vertex (step 0, GPU: `sort_normals.comp`): the
/// [`input_normals`] normalised ([`crate::math::normalized`]); a zero or non-finite one is
/// replaced by the normalised sum of the unnormalised normals `p × q` of its faces, in
/// adjacency order, and by +Z when that is zero too. The mesh is not validated: indices must be
/// in range. An adjacency is built only when some input normal cannot be normalised.
pub fn unit_normals<'a>(mesh: impl Into<MeshView<'a>>) -> Vec<[f32; 3]> {
    let mesh = mesh.into();
    // One pass, which notes whether some normal cannot be normalised.
    let unusable = AtomicBool::new(false);
    let direct: Vec<[f32; 3]> = map_input_normals(&mesh, |_, input| {
        normalized(Vec3::from(input)).map_or_else(
            || {
                unusable.store(true, Relaxed);
                [0.0; 3]
            },
            |n| n.to_array(),
        )
    });
    if !unusable.into_inner() {
        return direct;
    }
    let adjacency = Adjacency::build(mesh.indices, mesh.vertex_count());
    unit_normals_over(mesh, &adjacency)
}

impl Mesh {
    /// Fills in missing normals with angle-weighted smooth normals (see [`smooth_normals`]).
    pub fn with_smooth_normals(mut self) -> Self {
        if self.normals.is_none() {
            self.normals = Some(smooth_normals(&self.positions[..], &self.indices));
        }
        self
    }
}
