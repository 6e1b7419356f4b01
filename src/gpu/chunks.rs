//! Smaller chunks after a device out-of-memory: a mesh made of several independent pieces
//! (connected components: faces that share a vertex, or for mikktspace a welded vertex) can run
//! as several GPU submissions of whole pieces, and the results merge into exactly what the
//! whole mesh gives (per-vertex work never crosses a piece). A mesh of one piece cannot be
//! split; the caller falls back to the CPU.

use super::testing::LimitOverrides;
use super::{Gpu, GpuTimings};
use crate::error::{Error, Result};
use crate::mesh::Mesh;
use crate::tangents::{Stats, Tangents};
use crate::Algorithm;

/// Union-find root with path halving.
fn find(parent: &mut [u32], mut x: u32) -> u32 {
    while parent[x as usize] != x {
        parent[x as usize] = parent[parent[x as usize] as usize];
        x = parent[x as usize];
    }
    x
}

/// The faces of each independent piece, in face order, pieces ordered by their first face.
fn pieces(mesh: &Mesh, algorithm: Algorithm) -> Vec<Vec<u32>> {
    // Vertices with one key (a weld) interact: they are one vertex.
    let key = match algorithm.descriptor().gpu.piece_key {
        Some(key) => key(mesh),
        None => (0..mesh.vertex_count() as u32).collect(),
    };
    let mut parent: Vec<u32> = (0..mesh.vertex_count() as u32).collect();
    for tri in mesh.indices.chunks_exact(3) {
        let a = find(&mut parent, key[tri[0] as usize]);
        for &v in &tri[1..] {
            let b = find(&mut parent, key[v as usize]);
            let (low, high) = (a.min(b), a.max(b));
            parent[high as usize] = low;
        }
    }
    let mut piece_of_root = vec![u32::MAX; mesh.vertex_count()];
    let mut pieces: Vec<Vec<u32>> = Vec::new();
    for (f, tri) in mesh.indices.chunks_exact(3).enumerate() {
        let root = find(&mut parent, key[tri[0] as usize]) as usize;
        if piece_of_root[root] == u32::MAX {
            piece_of_root[root] = pieces.len() as u32;
            pieces.push(Vec::new());
        }
        pieces[piece_of_root[root] as usize].push(f as u32);
    }
    pieces
}

/// One chunk: its faces (ascending) and its vertices (ascending; the first chunk also takes the
/// vertices no face uses).
struct Chunk {
    faces: Vec<u32>,
    vertices: Vec<u32>,
}

fn chunk_mesh(mesh: &Mesh, chunk: &Chunk) -> Mesh {
    let mut local = vec![u32::MAX; mesh.vertex_count()];
    for (i, &v) in chunk.vertices.iter().enumerate() {
        local[v as usize] = i as u32;
    }
    Mesh {
        positions: chunk
            .vertices
            .iter()
            .map(|&v| mesh.positions[v as usize])
            .collect(),
        uvs: chunk
            .vertices
            .iter()
            .map(|&v| mesh.uvs[v as usize])
            .collect(),
        normals: mesh
            .normals
            .as_ref()
            .map(|n| chunk.vertices.iter().map(|&v| n[v as usize]).collect()),
        indices: chunk
            .faces
            .iter()
            .flat_map(|&f| (0..3).map(move |k| f as usize * 3 + k))
            .map(|c| local[mesh.indices[c] as usize])
            .collect(),
    }
}

/// Packs whole pieces, in order, into chunks of about `target` triangles.
fn pack(mesh: &Mesh, pieces: &[Vec<u32>], target: usize) -> Vec<Chunk> {
    let mut groups: Vec<Vec<u32>> = vec![Vec::new()];
    for piece in pieces {
        let current = groups.last_mut().expect("one group at least");
        if !current.is_empty() && current.len() + piece.len() > target {
            groups.push(Vec::new());
        }
        groups.last_mut().expect("just pushed").extend(piece);
    }
    let mut used = vec![false; mesh.vertex_count()];
    for &v in &mesh.indices {
        used[v as usize] = true;
    }
    groups
        .into_iter()
        .enumerate()
        .map(|(i, mut faces)| {
            faces.sort_unstable();
            let mut vertices: Vec<u32> = faces
                .iter()
                .flat_map(|&f| (0..3).map(move |k| mesh.indices[f as usize * 3 + k]))
                .collect();
            if i == 0 {
                vertices.extend((0..mesh.vertex_count() as u32).filter(|&v| !used[v as usize]));
            }
            vertices.sort_unstable();
            vertices.dedup();
            Chunk { faces, vertices }
        })
        .collect()
}

/// Results of the chunks merged into the whole mesh's: originals first, then every chunk's
/// extra vertices ordered by their source vertex (within a vertex, in the chunk's order), as
/// a whole-mesh run orders them.
fn merge(mesh: &Mesh, chunks: &[Chunk], results: &[Tangents]) -> Tangents {
    let vertex_count = mesh.vertex_count();
    let mut tangents = vec![[0.0f32; 4]; vertex_count];
    let mut extras: Vec<(u32, usize, usize)> = Vec::new();
    for (c, (chunk, result)) in chunks.iter().zip(results).enumerate() {
        let local_vertices = chunk.vertices.len();
        for (o, t) in result.tangents.iter().enumerate() {
            if o < local_vertices {
                tangents[chunk.vertices[o] as usize] = *t;
            } else {
                extras.push((chunk.vertices[result.source[o] as usize], c, o));
            }
        }
    }
    extras.sort_by_key(|&(source, c, o)| (source, c, o));
    let mut global_extra = std::collections::HashMap::with_capacity(extras.len());
    let mut source: Vec<u32> = (0..vertex_count as u32).collect();
    for (k, &(s, c, o)) in extras.iter().enumerate() {
        let result = &results[c];
        tangents.push(result.tangents[o]);
        source.push(s);
        global_extra.insert((c, o), (vertex_count + k) as u32);
    }
    let mut indices = vec![0u32; mesh.indices.len()];
    let mut stats = Stats::default();
    for (c, (chunk, result)) in chunks.iter().zip(results).enumerate() {
        for (j, &f) in chunk.faces.iter().enumerate() {
            for k in 0..3 {
                let local = result.indices[j * 3 + k] as usize;
                indices[f as usize * 3 + k] = if local < chunk.vertices.len() {
                    chunk.vertices[local]
                } else {
                    global_extra[&(c, local)]
                };
            }
        }
        // Every input vertex is in exactly one chunk, so the counts simply add up.
        stats += result.stats;
    }
    Tangents {
        morph_targets: Vec::new(),
        tangents,
        indices,
        source,
        fallback: Vec::new(),
        stats,
    }
}

impl Gpu {
    /// [`Gpu::compute`] in smaller chunks, for a mesh the device has no memory for: its
    /// independent pieces are packed into 2, 4, 8, ... chunks until every chunk fits. Returns
    /// the merged result (identical to a whole-mesh run), the summed timings and the number of
    /// chunks. Fails with [`Error::GpuOutOfMemory`] when the mesh is one piece or its largest
    /// piece does not fit either.
    pub fn compute_in_chunks(
        &self,
        mesh: &Mesh,
        algorithm: Algorithm,
        context: &str,
    ) -> Result<(Tangents, GpuTimings, usize)> {
        self.chunks_overridden(mesh, algorithm, context, &LimitOverrides::default())
    }

    /// [`Gpu::compute_in_chunks`] with the test hooks `overrides`.
    #[cfg(feature = "testing")]
    pub fn compute_in_chunks_with(
        &self,
        mesh: &Mesh,
        algorithm: Algorithm,
        context: &str,
        overrides: &LimitOverrides,
    ) -> Result<(Tangents, GpuTimings, usize)> {
        self.chunks_overridden(mesh, algorithm, context, overrides)
    }

    fn chunks_overridden(
        &self,
        mesh: &Mesh,
        algorithm: Algorithm,
        context: &str,
        overrides: &LimitOverrides,
    ) -> Result<(Tangents, GpuTimings, usize)> {
        crate::tangents::validate(&mesh.into(), context)?;
        let pieces = pieces(mesh, algorithm);
        if pieces.len() < 2 {
            return Err(Error::GpuOutOfMemory(format!(
                "{context}: one connected piece, it cannot run in smaller chunks"
            )));
        }
        let mut parts = 2usize;
        loop {
            let chunks = pack(mesh, &pieces, mesh.triangle_count().div_ceil(parts));
            let mut results = Vec::with_capacity(chunks.len());
            let mut timings = GpuTimings::default();
            let mut failure = None;
            for chunk in &chunks {
                match self.compute_overridden(
                    &chunk_mesh(mesh, chunk),
                    algorithm,
                    context,
                    overrides,
                ) {
                    Ok((result, t)) => {
                        timings.add(&t);
                        results.push(result);
                    }
                    Err(e) => {
                        failure = Some(e);
                        break;
                    }
                }
            }
            match failure {
                None => return Ok((merge(mesh, &chunks, &results), timings, chunks.len())),
                Some(e) if e.is_gpu_out_of_memory() && chunks.len() < pieces.len() => parts *= 2,
                Some(e) if e.is_gpu_out_of_memory() => {
                    return Err(Error::GpuOutOfMemory(format!(
                        "{context}: even its pieces one by one do not fit ({e})"
                    )))
                }
                Some(e) => return Err(e),
            }
        }
    }
}
