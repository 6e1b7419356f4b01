//! Vertex attributes as the file stores them (raw elements, sparse layouts) and the rule for a
//! tangent glTF accepts.

/// What makes `t` a tangent glTF refuses, if anything: not finite, xyz not of unit length
/// (within the Khronos validator's 0.00674), or w not exactly +1 or -1. The loader replaces such
/// an authored tangent; `tbn compare` counts it as agreeing with nothing.
pub fn tangent_problem(t: &[f32; 4]) -> Option<String> {
    let length = (t[0] as f64).hypot(t[1] as f64).hypot(t[2] as f64);
    if !t.iter().all(|x| x.is_finite()) {
        Some("is not finite".into())
    } else if (length - 1.0).abs() > 0.00674 {
        Some(format!("has length {length:.4}"))
    } else if t[3] != 1.0 && t[3] != -1.0 {
        Some(format!("has w = {}", t[3]))
    } else {
        None
    }
}

/// One vertex attribute as raw, tightly packed glTF elements, carried through untouched and
/// remapped when vertices are split.
#[derive(Debug, Clone, PartialEq)]
pub struct RawAttribute {
    /// The glTF semantic (`POSITION`, `COLOR_0`, `_CUSTOM`, ...).
    pub semantic: String,
    /// glTF componentType (5126 = float, ...).
    pub component_type: u32,
    /// glTF accessor type (`SCALAR`, `VEC2`, ...).
    pub kind: String,
    /// glTF `normalized` (integers read as [0, 1] or [-1, 1]).
    pub normalized: bool,
    /// Bytes per element.
    pub element_size: usize,
    /// The elements, tightly packed, little-endian.
    pub data: Vec<u8>,
    /// How the file stored it when it was a sparse accessor, so that the output stays sparse.
    pub sparse: Option<Sparse>,
}

/// A sparse accessor's layout: the elements its sparse section sets (their values are in
/// [`RawAttribute::data`]) over a base of zeros or of the base's own elements.
#[derive(Debug, Clone, PartialEq)]
pub struct Sparse {
    /// The elements the sparse section sets, ascending.
    pub indices: Vec<u32>,
    /// The base's elements before the sparse section, tightly packed; `None` for an accessor
    /// with no bufferView (zeros).
    pub base: Option<Vec<u8>>,
}

impl Sparse {
    /// The layout of the elements `source[0], source[1], ...` of an attribute whose elements
    /// are `element_size` bytes: every element copied from a set one is set.
    pub fn gathered(&self, source: &[u32], element_size: usize, count: usize) -> Sparse {
        let mut set = vec![false; count];
        for &i in &self.indices {
            set[i as usize] = true;
        }
        Sparse {
            indices: (0..source.len() as u32)
                .filter(|&v| set[source[v as usize] as usize])
                .collect(),
            base: self.base.as_ref().map(|base| {
                let mut out = Vec::with_capacity(source.len() * element_size);
                for &s in source {
                    let start = s as usize * element_size;
                    out.extend_from_slice(&base[start..start + element_size]);
                }
                out
            }),
        }
    }
}

impl RawAttribute {
    /// A float attribute from `[f32; N]` elements.
    pub fn from_floats<const N: usize>(semantic: &str, elements: &[[f32; N]]) -> Self {
        RawAttribute {
            semantic: semantic.to_string(),
            component_type: 5126,
            kind: match N {
                1 => "SCALAR",
                2 => "VEC2",
                3 => "VEC3",
                _ => "VEC4",
            }
            .to_string(),
            normalized: false,
            element_size: 4 * N,
            data: bytemuck::cast_slice(elements).to_vec(),
            sparse: None,
        }
    }

    /// The attribute of the elements `source[0], source[1], ...` (sparse stays sparse).
    pub fn gathered(&self, source: &[u32]) -> RawAttribute {
        RawAttribute {
            data: self.gather(source, self.element_size),
            sparse: self
                .sparse
                .as_ref()
                .map(|s| s.gathered(source, self.element_size, self.count())),
            ..self.clone()
        }
    }

    /// Number of elements.
    pub fn count(&self) -> usize {
        self.data.len() / self.element_size
    }

    /// The elements `source[0], source[1], ...`, each padded to `stride` bytes.
    pub fn gather(&self, source: &[u32], stride: usize) -> Vec<u8> {
        let mut out = vec![0u8; source.len() * stride];
        self.gather_into(source, stride, &mut out);
        out
    }

    /// [`RawAttribute::gather`] into `out` (`source.len() * stride` zeroed bytes).
    pub(crate) fn gather_into(&self, source: &[u32], stride: usize, out: &mut [u8]) {
        for (slot, &s) in out.chunks_exact_mut(stride).zip(source) {
            let start = s as usize * self.element_size;
            slot[..self.element_size].copy_from_slice(&self.data[start..start + self.element_size]);
        }
    }
}
