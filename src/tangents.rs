//! What every backend returns: per-vertex tangents after the mirror-seam split, with counts of
//! what happened, and the mesh validation both algorithms start with.

use crate::mesh::Mesh;

/// Counts of what happened to a mesh.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Stats {
    /// Triangles processed.
    pub triangles: usize,
    /// Vertices of the input.
    pub vertices_in: usize,
    /// Vertices of the output (input plus split).
    pub vertices_out: usize,
    /// Vertices added at mirror seams.
    pub split_vertices: usize,
    /// Faces with no usable tangent (det = 0, zero area or non-finite frame).
    pub degenerate_faces: usize,
    /// Faces whose UVs are mirrored (w = -1).
    pub mirrored_faces: usize,
    /// Output vertices whose tangent is the fallback frame.
    pub fallback_vertices: usize,
}

impl std::ops::AddAssign for Stats {
    /// Adds another mesh's counts (for scenes, batches and chunks).
    fn add_assign(&mut self, other: Stats) {
        self.triangles += other.triangles;
        self.vertices_in += other.vertices_in;
        self.vertices_out += other.vertices_out;
        self.split_vertices += other.split_vertices;
        self.degenerate_faces += other.degenerate_faces;
        self.mirrored_faces += other.mirrored_faces;
        self.fallback_vertices += other.fallback_vertices;
    }
}

/// Per-vertex tangents of a mesh, after splitting at mirror seams.
#[derive(Debug, Clone, PartialEq)]
pub struct Tangents {
    /// glTF `TANGENT` per output vertex: unit xyz, w = ±1.
    pub tangents: Vec<[f32; 4]>,
    /// The new index buffer (same triangles, split vertices substituted).
    pub indices: Vec<u32>,
    /// For each output vertex, the input vertex it copies (identity for the first
    /// `vertices_in`, then the split vertices).
    pub source: Vec<u32>,
    /// For each output vertex, whether its tangent is the fallback frame. Filled by the CPU
    /// backends; empty from the GPU backend, which reports only the count.
    pub fallback: Vec<bool>,
    /// What happened.
    pub stats: Stats,
    /// Per morph target, the TANGENT displacement of each output vertex on this split
    /// ([`crate::morph`]); `None` for a target that moves no position or normal. Empty until
    /// the targets are computed (`tbn::io::target_tangents`).
    pub morph_targets: MorphTangents,
}

impl Tangents {
    /// No tangents: the mesh's own indices and vertices, nothing split (for primitives that get
    /// no tangents); the stats count its triangles and vertices.
    pub fn unchanged(mesh: &Mesh) -> Self {
        Tangents {
            tangents: Vec::new(),
            indices: mesh.indices.clone(),
            source: (0..mesh.vertex_count() as u32).collect(),
            fallback: Vec::new(),
            stats: Stats {
                triangles: mesh.triangle_count(),
                vertices_in: mesh.vertex_count(),
                vertices_out: mesh.vertex_count(),
                ..Stats::default()
            },
            morph_targets: Vec::new(),
        }
    }
}

/// Per morph target of a primitive, the TANGENT displacement of each output vertex; `None` for
/// a target that moves no position or normal (its tangents are the base's).
pub type MorphTangents = Vec<Option<Vec<[f32; 3]>>>;

pub(crate) use crate::view::validate;

/// Angle in degrees between the xyz parts of two tangents (in f64, for comparisons).
pub fn angle_degrees(a: [f32; 4], b: [f32; 4]) -> f64 {
    let dot: f64 = (0..3).map(|k| a[k] as f64 * b[k] as f64).sum();
    let length = |v: [f32; 4]| (0..3).map(|k| (v[k] as f64).powi(2)).sum::<f64>().sqrt();
    (dot / (length(a) * length(b)))
        .clamp(-1.0, 1.0)
        .acos()
        .to_degrees()
}
