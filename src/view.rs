//! A borrowed mesh: the engine's own vertex buffers read where they lie (any stride, interleaved
//! or not, v-up or v-down texture coordinates), so the CPU algorithms run without copying them
//! into a [`Mesh`](crate::Mesh). [`Mesh`](crate::Mesh) is one case of it (tightly packed, v-up).

use crate::error::{Error, MeshProblem, Result};
use crate::parallel::{all_of, count_indices};

/// `len` items of `N` floats, the first at byte 0 of a borrowed byte slice and each next one
/// `stride` bytes further (so interleaved vertices are read where they lie). Floats are in the
/// machine's byte order and need no alignment.
#[derive(Debug, Clone, Copy)]
pub struct Strided<'a, const N: usize> {
    bytes: &'a [u8],
    stride: usize,
    len: usize,
}

impl<'a, const N: usize> Strided<'a, N> {
    /// `len` items `stride` bytes apart, starting at `bytes[0]` (slice the buffer at the
    /// attribute's offset first). `attribute` names it in the error: a stride smaller than `N`
    /// floats, or a slice too short for the last item.
    pub fn new(
        attribute: &'static str,
        bytes: &'a [u8],
        stride: usize,
        len: usize,
    ) -> Result<Self, MeshProblem> {
        let size = 4 * N;
        if stride < size {
            return Err(MeshProblem::StrideTooSmall {
                attribute,
                stride,
                size,
            });
        }
        let needed = match len.checked_sub(1) {
            None => Some(0),
            Some(last) => last.checked_mul(stride).and_then(|b| b.checked_add(size)),
        }
        .unwrap_or(usize::MAX);
        if needed > bytes.len() {
            return Err(MeshProblem::BufferTooSmall {
                attribute,
                needed,
                found: bytes.len(),
            });
        }
        // Cut at the end of the last item, so that `get`'s one bounds check also refuses
        // items past `len`.
        Ok(Strided {
            bytes: &bytes[..needed],
            stride,
            len,
        })
    }

    /// The items of a packed slice.
    pub fn from_slice(items: &'a [[f32; N]]) -> Self {
        Strided {
            bytes: bytemuck::cast_slice(items),
            stride: 4 * N,
            len: items.len(),
        }
    }

    /// Number of items.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Item `i`; panics when `i >= len`, like slice indexing.
    #[inline(always)]
    pub fn get(&self, i: usize) -> [f32; N] {
        // `bytes` ends with the last item: item `len` and later start at or past its start
        // plus `stride >= 4 N` (saturated, never wrapped), so they fail the bounds check.
        let start = i.saturating_mul(self.stride);
        bytemuck::pod_read_unaligned(&self.bytes[start..start + 4 * N])
    }

    /// The items as a slice when they are packed and aligned (a [`Mesh`](crate::Mesh)'s are).
    pub fn as_slice(&self) -> Option<&'a [[f32; N]]> {
        if self.stride != 4 * N {
            return None;
        }
        bytemuck::try_cast_slice(self.bytes).ok()
    }

    /// The first non-finite component, as (item, value).
    fn first_non_finite(&self) -> Option<(usize, f32)> {
        let finite = |item: &[f32; N]| item.iter().all(|x| x.is_finite());
        let all_finite = match self.as_slice() {
            Some(items) => all_of(items.as_flattened(), |x| x.is_finite()),
            None => count_indices(self.len, |i| !finite(&self.get(i))) == 0,
        };
        if all_finite {
            return None;
        }
        (0..self.len).find_map(|i| {
            let item = self.get(i);
            item.iter().find(|x| !x.is_finite()).map(|&x| (i, x))
        })
    }
}

/// What the algorithms read vertex attributes through: a packed slice (a [`Mesh`](crate::Mesh)'s, read as
/// fast as plain indexing) or a [`Strided`] view. Each algorithm is compiled once for each, so
/// a `Mesh` pays nothing for the engine case.
pub trait Attribute<const N: usize>: Copy + Send + Sync {
    /// Number of items.
    fn count(&self) -> usize;
    /// Item `i`; panics when `i >= count`.
    fn at(&self, i: usize) -> [f32; N];
}

impl<const N: usize> Attribute<N> for &[[f32; N]] {
    fn count(&self) -> usize {
        self.len()
    }
    #[inline(always)]
    fn at(&self, i: usize) -> [f32; N] {
        self[i]
    }
}

impl<const N: usize> Attribute<N> for Strided<'_, N> {
    fn count(&self) -> usize {
        self.len
    }
    #[inline(always)]
    fn at(&self, i: usize) -> [f32; N] {
        self.get(i)
    }
}

impl Attribute<2> for Uvs<'_> {
    fn count(&self) -> usize {
        self.len()
    }
    #[inline(always)]
    fn at(&self, i: usize) -> [f32; 2] {
        self.get(i)
    }
}

/// Texture coordinates as the math reads them, v-up: `values` as stored, and whether they are
/// v-down (glTF, Direct3D), in which case `(u, 1 - v)` is read (as tbn's glTF loader does).
#[derive(Debug, Clone, Copy)]
pub struct Uvs<'a> {
    /// The coordinates as stored.
    pub values: Strided<'a, 2>,
    /// Whether `values` are v-down.
    pub v_down: bool,
}

impl<'a> Uvs<'a> {
    /// v-up coordinates as stored.
    pub fn v_up(values: Strided<'a, 2>) -> Self {
        Uvs {
            values,
            v_down: false,
        }
    }

    /// The v-up coordinate of vertex `i`.
    #[inline(always)]
    pub(crate) fn get(&self, i: usize) -> [f32; 2] {
        let [u, v] = self.values.get(i);
        if self.v_down {
            [u, 1.0 - v]
        } else {
            [u, v]
        }
    }

    /// Number of vertices.
    pub(crate) fn len(&self) -> usize {
        self.values.len()
    }
}

/// A triangle mesh whose buffers are borrowed: what the CPU algorithms read. Build one over an
/// engine's vertex buffers with [`Strided::new`], or take a [`Mesh`](crate::Mesh)'s with `MeshView::from`.
#[derive(Debug, Clone, Copy)]
pub struct MeshView<'a> {
    /// Vertex positions.
    pub positions: Strided<'a, 3>,
    /// Texture coordinates.
    pub uvs: Uvs<'a>,
    /// Vertex normals, if the mesh has them (angle-weighted smooth ones are computed when not).
    pub normals: Option<Strided<'a, 3>>,
    /// Three per triangle, counter-clockwise.
    pub indices: &'a [u32],
}

/// Positions and v-up uvs as packed slices ([`MeshView::packed`]).
pub(crate) type PackedGeometry<'a> = (&'a [[f32; 3]], &'a [[f32; 2]]);

impl<'a> MeshView<'a> {
    /// The positions and uvs as packed slices, v-up, when they are (a [`Mesh`](crate::Mesh)'s are): the
    /// algorithms then read them by plain indexing.
    pub(crate) fn packed(&self) -> Option<PackedGeometry<'a>> {
        if self.uvs.v_down {
            return None;
        }
        Some((self.positions.as_slice()?, self.uvs.values.as_slice()?))
    }

    /// Number of triangles (indices / 3).
    pub fn triangle_count(&self) -> usize {
        self.indices.len() / 3
    }

    /// Number of vertices.
    pub fn vertex_count(&self) -> usize {
        self.positions.len()
    }

    /// Checks everything the math relies on: index count a multiple of 3, every index in range,
    /// attribute counts equal to the position count, and finite values. Runs before any math.
    pub fn validate(&self) -> Result<(), MeshProblem> {
        let vertex_count = self.vertex_count();
        if self.indices.len() % 3 != 0 {
            return Err(MeshProblem::IndexCountNotMultipleOf3(self.indices.len()));
        }
        let counts = [
            ("TEXCOORD", Some(self.uvs.len())),
            ("NORMAL", self.normals.map(|n| n.len())),
        ];
        for (attribute, count) in counts {
            if let Some(found) = count.filter(|&found| found != vertex_count) {
                return Err(MeshProblem::CountMismatch {
                    attribute: attribute.into(),
                    expected: vertex_count,
                    found,
                });
            }
        }
        // A fast pass first; the search only when it fails.
        if !all_of(self.indices, |&i| (i as usize) < vertex_count) {
            if let Some((position, &value)) = self
                .indices
                .iter()
                .enumerate()
                .find(|(_, &i)| i as usize >= vertex_count)
            {
                return Err(MeshProblem::IndexOutOfRange {
                    position,
                    value,
                    vertex_count,
                });
            }
        }
        let attributes = [
            ("POSITION", Some(self.positions.first_non_finite())),
            ("TEXCOORD", Some(self.uvs.values.first_non_finite())),
            ("NORMAL", self.normals.map(|n| n.first_non_finite())),
        ];
        for (attribute, found) in attributes {
            if let Some(Some((vertex, value))) = found {
                return Err(MeshProblem::NonFinite {
                    attribute,
                    vertex,
                    value,
                });
            }
        }
        Ok(())
    }
}

/// [`MeshView::validate`] plus "at least one triangle", as the error both backends report.
pub(crate) fn validate(mesh: &MeshView, context: &str) -> Result<()> {
    mesh.validate().map_err(|problem| Error::InvalidMesh {
        context: context.to_string(),
        problem,
    })?;
    if mesh.indices.is_empty() {
        return Err(Error::InvalidMesh {
            context: context.to_string(),
            problem: MeshProblem::NoTriangles,
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::Mesh;

    #[test]
    fn strided_reads_interleaved_items_at_any_offset() {
        // Three vertices of 7 floats (position, uv, one more), read from byte 4 on.
        let floats: Vec<f32> = (0..22).map(|k| k as f32).collect();
        let bytes: &[u8] = bytemuck::cast_slice(&floats);
        let positions = Strided::<3>::new("POSITION", &bytes[4..], 28, 3).unwrap();
        assert_eq!(positions.get(0), [1.0, 2.0, 3.0]);
        assert_eq!(positions.get(2), [15.0, 16.0, 17.0]);
        assert_eq!(positions.as_slice(), None);
        let uvs = Uvs {
            values: Strided::<2>::new("TEXCOORD", &bytes[16..], 28, 3).unwrap(),
            v_down: true,
        };
        assert_eq!(uvs.get(1), [11.0, 1.0 - 12.0]);
    }

    #[test]
    fn strided_refuses_short_buffers_and_small_strides() {
        let bytes = [0u8; 40];
        assert_eq!(
            Strided::<3>::new("NORMAL", &bytes, 8, 1).unwrap_err(),
            MeshProblem::StrideTooSmall {
                attribute: "NORMAL",
                stride: 8,
                size: 12
            }
        );
        assert_eq!(
            Strided::<3>::new("NORMAL", &bytes, 16, 3).unwrap_err(),
            MeshProblem::BufferTooSmall {
                attribute: "NORMAL",
                needed: 44,
                found: 40
            }
        );
        assert!(Strided::<3>::new("NORMAL", &bytes, 14, 3).is_ok());
        assert!(Strided::<3>::new("NORMAL", &bytes, usize::MAX, 2).is_err());
        assert!(Strided::<3>::new("NORMAL", &[], 12, 0).is_ok());
    }

    #[test]
    fn a_view_finds_the_problems_a_mesh_has() {
        let mesh = Mesh {
            positions: vec![[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
            uvs: vec![[0.0; 2], [1.0, 0.0], [0.0, f32::NAN]],
            normals: None,
            indices: vec![0, 1, 2],
        };
        let floats: Vec<f32> = mesh
            .positions
            .iter()
            .zip(&mesh.uvs)
            .flat_map(|(p, t)| [p[0], p[1], p[2], t[0], t[1]])
            .collect();
        let bytes: &[u8] = bytemuck::cast_slice(&floats);
        let view = MeshView {
            positions: Strided::new("POSITION", bytes, 20, 3).unwrap(),
            uvs: Uvs::v_up(Strided::new("TEXCOORD", &bytes[12..], 20, 3).unwrap()),
            normals: None,
            indices: &mesh.indices,
        };
        let expected = MeshProblem::NonFinite {
            attribute: "TEXCOORD",
            vertex: 2,
            value: f32::NAN,
        };
        assert_eq!(
            format!("{:?}", view.validate()),
            format!("{:?}", Err::<(), _>(expected))
        );
        assert_eq!(
            format!("{:?}", mesh.validate()),
            format!("{:?}", view.validate())
        );
    }
}
