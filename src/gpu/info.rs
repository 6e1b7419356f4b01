//! The info buffer's header, as the passes leave it, and its decoding into the counts and the
//! [`MeshProblem`] the CPU's validation would have given. `shaders/common.glsl` (`INFO_*`) is
//! its twin.

use crate::error::MeshProblem;

/// Words of the info buffer's header; the split sources follow.
pub const INFO_WORDS: usize = 12;

/// Header words, in order: split vertices, fallback vertices, degenerate faces, mirrored faces,
/// then four problem reports of two words each: `1 +` the position of the first offender (0:
/// none) and its value (an index, or a coordinate's bits).
pub(super) mod word {
    pub(crate) const SPLITS: usize = 0;
    pub(crate) const FALLBACKS: usize = 1;
    pub(crate) const DEGENERATE: usize = 2;
    pub(crate) const MIRRORED: usize = 3;
    /// The first corner whose index is not below the vertex count.
    pub(crate) const BAD_INDEX: usize = 4;
    /// The first vertex with a non-finite position, uv and normal coordinate.
    pub(crate) const NON_FINITE: [(usize, &str); 3] =
        [(6, "POSITION"), (8, "TEXCOORD"), (10, "NORMAL")];
}

/// What the info buffer's header says about one recorded mesh.
#[derive(Debug, Clone, PartialEq)]
pub struct InfoHeader {
    /// Vertices added at splits: the output has `vertex_count + split_vertices` vertices, and
    /// output vertex `vertex_count + k` copies input vertex `info[INFO_WORDS + k]`.
    pub split_vertices: u32,
    /// Output vertices whose tangent is the fallback frame.
    pub fallback_vertices: u32,
    /// Faces with no usable tangent.
    pub degenerate_faces: u32,
    /// Faces with mirrored UVs.
    pub mirrored_faces: u32,
    /// The first problem the CPU's validation reports for the same input, in the same order
    /// (indices, then positions, uvs and normals). With a problem the outputs are still in
    /// bounds and defined (indices clamped to vertex 0, non-finite vectors read as zero), but
    /// they are not tangents of the input.
    pub problem: Option<MeshProblem>,
}

impl InfoHeader {
    /// Decodes the first [`INFO_WORDS`] words of an info buffer written for a mesh of
    /// `vertex_count` vertices.
    pub fn decode(words: &[u32; INFO_WORDS], vertex_count: u32) -> InfoHeader {
        let reported = |at: usize| {
            words[at]
                .checked_sub(1)
                .map(|p| (p as usize, words[at + 1]))
        };
        let bad_index =
            reported(word::BAD_INDEX).map(|(position, value)| MeshProblem::IndexOutOfRange {
                position,
                value,
                vertex_count: vertex_count as usize,
            });
        let problem = bad_index.or_else(|| {
            word::NON_FINITE.iter().find_map(|&(at, attribute)| {
                reported(at).map(|(vertex, bits)| MeshProblem::NonFinite {
                    attribute,
                    vertex,
                    value: f32::from_bits(bits),
                })
            })
        });
        InfoHeader {
            split_vertices: words[word::SPLITS],
            fallback_vertices: words[word::FALLBACKS],
            degenerate_faces: words[word::DEGENERATE],
            mirrored_faces: words[word::MIRRORED],
            problem,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_clean_header_has_no_problem_and_its_counts() {
        let mut words = [0; INFO_WORDS];
        words[..4].copy_from_slice(&[5, 1, 2, 3]);
        let header = InfoHeader::decode(&words, 10);
        assert_eq!(header.split_vertices, 5);
        assert_eq!(header.fallback_vertices, 1);
        assert_eq!(header.degenerate_faces, 2);
        assert_eq!(header.mirrored_faces, 3);
        assert_eq!(header.problem, None);
    }

    #[test]
    fn a_bad_index_comes_before_non_finite_values_as_on_the_cpu() {
        let mut words = [0; INFO_WORDS];
        words[6] = 3;
        words[7] = f32::NAN.to_bits();
        words[10] = 1;
        words[11] = f32::INFINITY.to_bits();
        let nan = InfoHeader::decode(&words, 10).problem;
        assert!(
            matches!(nan, Some(MeshProblem::NonFinite { attribute: "POSITION", vertex: 2, value }) if value.is_nan()),
            "{nan:?}"
        );
        words[4] = 8;
        words[5] = 0x3fff_ffff;
        assert_eq!(
            InfoHeader::decode(&words, 10).problem,
            Some(MeshProblem::IndexOutOfRange {
                position: 7,
                value: 0x3fff_ffff,
                vertex_count: 10
            })
        );
    }
}
