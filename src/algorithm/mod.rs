//! The algorithms, and what each one is and needs in one [`Descriptor`] that the rest of the
//! library reads: the CPU entry point, the memory check, the output bounds and the GPU
//! recording (its pass recipe). An algorithm is its module (the specification, the CPU code,
//! the descriptor with its GPU recipe) and one variant here.

mod descriptor;

pub(crate) use descriptor::Descriptor;

/// Which tangent algorithm to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
#[non_exhaustive]
pub enum Algorithm {
    /// MikkTSpace's rules ([`crate::mikktspace`]): matches Blender, Substance, xNormal,
    /// Marmoset and Unity bakes, and the glTF specification's choice for missing tangents.
    #[default]
    Mikktspace,
    /// Lengyel's method: summed face tangents, split at mirror seams ([`crate::lengyel`]).
    Lengyel,
}

impl Algorithm {
    /// Every algorithm, in the order of their C values (`TBN_ALGORITHM_*`).
    pub const ALL: [Algorithm; 2] = [Algorithm::Mikktspace, Algorithm::Lengyel];

    /// What the algorithm is and needs.
    pub(crate) fn descriptor(self) -> &'static Descriptor {
        match self {
            Algorithm::Mikktspace => &crate::mikktspace::DESCRIPTOR,
            Algorithm::Lengyel => &crate::lengyel::DESCRIPTOR,
        }
    }

    /// The name used on the command line and in reports.
    pub fn name(self) -> &'static str {
        self.descriptor().name
    }

    /// One line on what the algorithm is, for help texts.
    pub fn summary(self) -> &'static str {
        self.descriptor().summary
    }

    /// The algorithm called `name` ([`Algorithm::name`]).
    pub fn from_name(name: &str) -> Option<Algorithm> {
        Algorithm::ALL.into_iter().find(|a| a.name() == name)
    }

    /// An upper bound on the memory the CPU backend allocates for a mesh (the sum of its
    /// per-face and per-vertex arrays, inputs excluded).
    pub(crate) fn cpu_working_memory(self, triangles: usize, vertices: usize) -> usize {
        let (per_triangle, per_vertex) = self.descriptor().working_bytes;
        triangles
            .saturating_mul(per_triangle)
            .saturating_add(vertices.saturating_mul(per_vertex))
    }

    /// The most output vertices the algorithm makes for a mesh of `corners` indices and
    /// `vertices` vertices.
    pub fn max_output_vertices(self, corners: usize, vertices: usize) -> usize {
        let extra = self.extra_output_vertices(vertices as u64, corners as u64);
        usize::try_from(extra)
            .unwrap_or(usize::MAX)
            .saturating_add(vertices)
    }

    /// The most output vertices beyond the input's `vertices` for `corners` indices.
    pub(crate) fn extra_output_vertices(self, vertices: u64, corners: u64) -> u64 {
        let (per_vertex, per_corner) = self.descriptor().extra_vertices;
        vertices
            .saturating_mul(per_vertex)
            .saturating_add(corners.saturating_mul(per_corner))
    }
}
