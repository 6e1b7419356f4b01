//! The compute passes (one SPIR-V module each) and the recipe type each algorithm describes
//! its own passes with ([`Recipe`]); the recorder (`record.rs`) runs the shared adjacency
//! passes and then the algorithm's recipe.

/// What a pass dispatches over.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Items {
    /// One invocation per input vertex.
    Vertices,
    /// One per triangle.
    Faces,
    /// One per corner (index).
    Corners,
}

/// One step of a recipe.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Step {
    /// A pass over `Items`, with its `which` push constant, and the barrier after it.
    Pass(Pass, Items, u32),
    /// A prefix sum over scan `which` (`ScanChunks`, `ScanTotals`, `ScanAdd`).
    Scan(u32),
    /// A timestamp: the stage of this name starts here.
    Stage(&'static str),
}

/// An algorithm's GPU passes, after the shared adjacency (`CountCorners`, a scan,
/// `ScatterCorners`, `SortNormals`).
pub(crate) struct Recipe {
    /// The name of the stage the shared adjacency starts (and the first steps continue).
    pub(crate) first_stage: &'static str,
    /// The passes, in order, with their scans and the stages they start.
    pub(crate) steps: &'static [Step],
    /// The last pass (no barrier after it: the caller's follows).
    pub(crate) last: (Pass, Items),
    /// Words of face scratch per triangle; the layout is in the algorithm's shaders.
    pub(crate) face_words: u64,
    /// The most corners a mesh may have (ids the passes store in fewer bits).
    pub(crate) corner_limit: u64,
    /// The key under which vertices are one vertex to the passes (a weld), for splitting a
    /// mesh into independent pieces; `None`: each vertex is its own.
    pub(crate) piece_key: Option<fn(&crate::Mesh) -> Vec<u32>>,
}

/// Stages every recipe times (the first, then one per [`Step::Stage`]): the timestamp
/// layout of a standalone run holds this many.
pub(crate) const STAGES: usize = 5;

/// The passes every algorithm starts with: the adjacency of the input vertices.
pub(crate) const SHARED: [Pass; 6] = [
    Pass::CountCorners,
    Pass::ScanChunks,
    Pass::ScanTotals,
    Pass::ScanAdd,
    Pass::ScatterCorners,
    Pass::SortNormals,
];

impl Recipe {
    /// Whether the recipe records `pass`.
    pub(crate) fn uses(&self, pass: Pass) -> bool {
        SHARED.contains(&pass)
            || self.last.0 == pass
            || self.steps.iter().any(|step| match *step {
                Step::Pass(p, _, _) => p == pass,
                Step::Scan(_) => {
                    matches!(pass, Pass::ScanChunks | Pass::ScanTotals | Pass::ScanAdd)
                }
                Step::Stage(_) => false,
            })
    }

    /// The stages timed, in the order they run: the first, then one per [`Step::Stage`].
    pub(crate) fn stage_names(&self) -> Vec<&'static str> {
        std::iter::once(self.first_stage)
            .chain(self.steps.iter().filter_map(|step| match *step {
                Step::Stage(name) => Some(name),
                _ => None,
            }))
            .collect()
    }
}

/// The passes, in recording order of first use; one SPIR-V module each.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Pass {
    CountCorners,
    ScanChunks,
    ScanTotals,
    ScanAdd,
    ScatterCorners,
    SortNormals,
    FaceFrames,
    ResolveOrientation,
    VertexFrames,
    AssembleVertices,
    AssembleIndices,
    WeldInsert,
    WeldResolve,
    MikkFaces,
    MikkNeighbors,
    MikkOrientation,
    MikkGroups,
    MikkAssembleCount,
    MikkAssemble,
}

pub(crate) const PASSES: [(Pass, &[u8]); 19] = [
    (
        Pass::CountCorners,
        include_bytes!("../../shaders/spv/count_corners.spv"),
    ),
    (
        Pass::ScanChunks,
        include_bytes!("../../shaders/spv/scan_chunks.spv"),
    ),
    (
        Pass::ScanTotals,
        include_bytes!("../../shaders/spv/scan_totals.spv"),
    ),
    (
        Pass::ScanAdd,
        include_bytes!("../../shaders/spv/scan_add.spv"),
    ),
    (
        Pass::ScatterCorners,
        include_bytes!("../../shaders/spv/scatter_corners.spv"),
    ),
    (
        Pass::SortNormals,
        include_bytes!("../../shaders/spv/sort_normals.spv"),
    ),
    (
        Pass::FaceFrames,
        include_bytes!("../../shaders/spv/face_frames.spv"),
    ),
    (
        Pass::ResolveOrientation,
        include_bytes!("../../shaders/spv/resolve_orientation.spv"),
    ),
    (
        Pass::VertexFrames,
        include_bytes!("../../shaders/spv/vertex_frames.spv"),
    ),
    (
        Pass::AssembleVertices,
        include_bytes!("../../shaders/spv/assemble_vertices.spv"),
    ),
    (
        Pass::AssembleIndices,
        include_bytes!("../../shaders/spv/assemble_indices.spv"),
    ),
    (
        Pass::WeldInsert,
        include_bytes!("../../shaders/spv/weld_insert.spv"),
    ),
    (
        Pass::WeldResolve,
        include_bytes!("../../shaders/spv/weld_resolve.spv"),
    ),
    (
        Pass::MikkFaces,
        include_bytes!("../../shaders/spv/mikk_faces.spv"),
    ),
    (
        Pass::MikkNeighbors,
        include_bytes!("../../shaders/spv/mikk_neighbors.spv"),
    ),
    (
        Pass::MikkOrientation,
        include_bytes!("../../shaders/spv/mikk_orientation.spv"),
    ),
    (
        Pass::MikkGroups,
        include_bytes!("../../shaders/spv/mikk_groups.spv"),
    ),
    (
        Pass::MikkAssembleCount,
        include_bytes!("../../shaders/spv/mikk_assemble_count.spv"),
    ),
    (
        Pass::MikkAssemble,
        include_bytes!("../../shaders/spv/mikk_assemble.spv"),
    ),
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_recipe_times_the_stages_the_timestamps_hold() {
        for algorithm in crate::Algorithm::ALL {
            let recipe = &algorithm.descriptor().gpu;
            assert_eq!(recipe.stage_names().len(), STAGES, "{}", algorithm.name());
            assert!(recipe.uses(recipe.last.0));
        }
    }
}
