//! How tangents are stored, and the specification of the stored bits (the GPU's final vertex
//! pass writes the same bits, `shaders/final_vertices.comp`):
//!
//! - `Float`: the tangent as four 32-bit floats.
//! - `Snorm16`, `Snorm8`: KHR_mesh_quantization's normalized integers (the glTF writer's
//!   options): each component clamped to [-1, 1], scaled by 32767 or 127 and rounded to the
//!   nearest integer, ties to even (GLSL's `roundEven`); decoded as glTF says,
//!   `max(c / max, -1)`.
//! - `Octahedral16`: the tangent direction in one word, octahedral: `p = xy / (|x| + |y| + |z|)`,
//!   folded `p = (1 - |p.yx|) * sign(p)` (sign of 0 is +1) when `z < 0`, each half snorm16 as
//!   above; the lowest bit of the second half is the sign of w (1 for -1).
//! - `QTangent16`: the whole frame as a unit quaternion, snorm16 ×4 (x, y, z, w): the rotation
//!   whose columns are the tangent, `normal × tangent` and the normal (Shepperd's method, the
//!   branch on the largest diagonal term), normalised, its w made non-negative and at least
//!   1/32767 (so that w never rounds to zero), then the whole quaternion negated when the
//!   tangent's w is -1: the sign of the stored w is the bitangent sign.
//!
//! In every format w comes back exactly.

use crate::math::cross;
use glam::Vec3;

/// The stored form of a tangent (and, for `QTangent16`, of the whole frame).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
pub enum TangentFormat {
    /// 32-bit floats, 16 bytes per tangent (glTF's core type).
    #[default]
    Float,
    /// Normalized signed 16-bit integers, 8 bytes per tangent (KHR_mesh_quantization).
    Snorm16,
    /// Normalized signed 8-bit integers, 4 bytes per tangent (KHR_mesh_quantization).
    Snorm8,
    /// Octahedral direction in two snorm16 halves, w in the lowest bit: 4 bytes.
    Octahedral16,
    /// The frame (tangent, bitangent, normal) as a quaternion, snorm16 ×4: 8 bytes that replace
    /// the normal too.
    QTangent16,
}

impl TangentFormat {
    /// Every format.
    pub const ALL: [TangentFormat; 5] = [
        TangentFormat::Float,
        TangentFormat::Snorm16,
        TangentFormat::Snorm8,
        TangentFormat::Octahedral16,
        TangentFormat::QTangent16,
    ];

    /// The name used on the command line and in messages.
    pub fn name(self) -> &'static str {
        match self {
            TangentFormat::Float => "float",
            TangentFormat::Snorm16 => "snorm16",
            TangentFormat::Snorm8 => "snorm8",
            TangentFormat::Octahedral16 => "octahedral16",
            TangentFormat::QTangent16 => "qtangent16",
        }
    }

    /// 32-bit words per stored tangent: 4, 2, 1, 1, 2.
    pub fn words(self) -> usize {
        match self {
            TangentFormat::Float => 4,
            TangentFormat::Snorm16 | TangentFormat::QTangent16 => 2,
            TangentFormat::Snorm8 | TangentFormat::Octahedral16 => 1,
        }
    }

    /// glTF's componentType for a `TANGENT` stored this way (5126 float, 5122 short, 5120
    /// byte); `None` for the formats glTF has no attribute type for.
    pub fn gltf_component_type(self) -> Option<u32> {
        match self {
            TangentFormat::Float => Some(5126),
            TangentFormat::Snorm16 => Some(5122),
            TangentFormat::Snorm8 => Some(5120),
            TangentFormat::Octahedral16 | TangentFormat::QTangent16 => None,
        }
    }

    /// The stored words of `tangent` at unit `normal` (the normal only matters to
    /// `QTangent16`); the first [`TangentFormat::words`] are used. Little-endian halves and
    /// bytes: the first component in the lowest bits.
    pub fn encode(self, tangent: [f32; 4], normal: [f32; 3]) -> [u32; 4] {
        let mut words = [0u32; 4];
        match self {
            TangentFormat::Float => words = tangent.map(f32::to_bits),
            TangentFormat::Snorm16 => {
                let c = tangent.map(snorm16);
                words[0] = halves(c[0], c[1]);
                words[1] = halves(c[2], c[3]);
            }
            TangentFormat::Snorm8 => {
                words[0] = u32::from_le_bytes(tangent.map(|x| snorm8(x) as u8));
            }
            TangentFormat::Octahedral16 => {
                let [x, y] = octahedral(Vec3::new(tangent[0], tangent[1], tangent[2]));
                let sign = i16::from(tangent[3] < 0.0);
                words[0] = halves(snorm16(x), (snorm16(y) & !1) | sign);
            }
            TangentFormat::QTangent16 => {
                let c = qtangent(tangent, normal).map(snorm16);
                words[0] = halves(c[0], c[1]);
                words[1] = halves(c[2], c[3]);
            }
        }
        words
    }

    /// What [`TangentFormat::encode`] stored in `words`, as a reader decodes it: the tangent
    /// (unit for the direction formats), and for `QTangent16` the normal too.
    pub fn decode(self, words: &[u32]) -> ([f32; 4], Option<[f32; 3]>) {
        let split = |w: u32| [w as u16 as i16, (w >> 16) as u16 as i16];
        match self {
            TangentFormat::Float => (std::array::from_fn(|k| f32::from_bits(words[k])), None),
            TangentFormat::Snorm16 => {
                let [a, b] = split(words[0]);
                let [c, d] = split(words[1]);
                ([a, b, c, d].map(unsnorm16), None)
            }
            TangentFormat::Snorm8 => (words[0].to_le_bytes().map(|b| unsnorm8(b as i8)), None),
            TangentFormat::Octahedral16 => {
                let [x, y] = split(words[0]);
                let w = if y & 1 == 1 { -1.0 } else { 1.0 };
                let t = from_octahedral(unsnorm16(x), unsnorm16(y & !1));
                ([t.x, t.y, t.z, w], None)
            }
            TangentFormat::QTangent16 => {
                let [x, y] = split(words[0]);
                let [z, w] = split(words[1]);
                let q = [x, y, z, w].map(unsnorm16);
                let sign = if q[3] < 0.0 { -1.0 } else { 1.0 };
                let length = q.iter().map(|c| c * c).sum::<f32>().sqrt();
                let [x, y, z, w] = q.map(|c| c / length);
                let t = [
                    1.0 - 2.0 * (y * y + z * z),
                    2.0 * (x * y + w * z),
                    2.0 * (x * z - w * y),
                ];
                let n = [
                    2.0 * (x * z + w * y),
                    2.0 * (y * z - w * x),
                    1.0 - 2.0 * (x * x + y * y),
                ];
                ([t[0], t[1], t[2], sign], Some(n))
            }
        }
    }

    /// The tangents stored for a glTF `TANGENT` (a format with a
    /// [`TangentFormat::gltf_component_type`]), little-endian, written into `out`, `4 words()`
    /// bytes per tangent.
    pub fn encode_for_gltf_into(self, tangents: &[[f32; 4]], out: &mut [u8]) {
        let words = self.words();
        for (&t, bytes) in tangents.iter().zip(out.chunks_exact_mut(words * 4)) {
            for (word, slot) in self.encode(t, [0.0, 0.0, 1.0])[..words]
                .iter()
                .zip(bytes.chunks_exact_mut(4))
            {
                slot.copy_from_slice(&word.to_le_bytes());
            }
        }
    }
}

/// Two 16-bit values in one word, the first in the low half.
fn halves(low: i16, high: i16) -> u32 {
    low as u16 as u32 | (high as u16 as u32) << 16
}

/// -1 or +1, with +1 for zero (GLSL's `sign` gives 0 there; the shader spells it out).
fn sign_not_zero(x: f32) -> f32 {
    if x >= 0.0 {
        1.0
    } else {
        -1.0
    }
}

/// The octahedral coordinates of direction `v` (see the module docs).
fn octahedral(v: Vec3) -> [f32; 2] {
    let l1 = v.x.abs() + v.y.abs() + v.z.abs();
    let (x, y) = (v.x / l1, v.y / l1);
    if v.z < 0.0 {
        [
            (1.0 - y.abs()) * sign_not_zero(x),
            (1.0 - x.abs()) * sign_not_zero(y),
        ]
    } else {
        [x, y]
    }
}

/// The unit direction of octahedral coordinates `(x, y)`.
fn from_octahedral(x: f32, y: f32) -> Vec3 {
    let z = 1.0 - x.abs() - y.abs();
    let (x, y) = if z < 0.0 {
        (
            (1.0 - y.abs()) * sign_not_zero(x),
            (1.0 - x.abs()) * sign_not_zero(y),
        )
    } else {
        (x, y)
    };
    Vec3::new(x, y, z).normalize()
}

/// The smallest stored quaternion w: one snorm16 step, so that w keeps its sign.
const QTANGENT_BIAS: f32 = 1.0 / 32767.0; // 0x38000100, as the shader spells it

/// The quaternion (x, y, z, w) of the frame of `tangent` at `normal` (see the module docs).
fn qtangent(tangent: [f32; 4], normal: [f32; 3]) -> [f32; 4] {
    let t = Vec3::new(tangent[0], tangent[1], tangent[2]);
    let n = Vec3::from(normal);
    let b = cross(n, t);
    // Columns t, b, n: m[row][column].
    let m = [[t.x, b.x, n.x], [t.y, b.y, n.y], [t.z, b.z, n.z]];
    let trace = m[0][0] + m[1][1] + m[2][2];
    let q = if trace > 0.0 {
        let s = (trace + 1.0).sqrt() * 2.0;
        [
            (m[2][1] - m[1][2]) / s,
            (m[0][2] - m[2][0]) / s,
            (m[1][0] - m[0][1]) / s,
            0.25 * s,
        ]
    } else if m[0][0] > m[1][1] && m[0][0] > m[2][2] {
        let s = (1.0 + m[0][0] - m[1][1] - m[2][2]).sqrt() * 2.0;
        [
            0.25 * s,
            (m[0][1] + m[1][0]) / s,
            (m[0][2] + m[2][0]) / s,
            (m[2][1] - m[1][2]) / s,
        ]
    } else if m[1][1] > m[2][2] {
        let s = (1.0 + m[1][1] - m[0][0] - m[2][2]).sqrt() * 2.0;
        [
            (m[0][1] + m[1][0]) / s,
            0.25 * s,
            (m[1][2] + m[2][1]) / s,
            (m[0][2] - m[2][0]) / s,
        ]
    } else {
        let s = (1.0 + m[2][2] - m[0][0] - m[1][1]).sqrt() * 2.0;
        [
            (m[0][2] + m[2][0]) / s,
            (m[1][2] + m[2][1]) / s,
            0.25 * s,
            (m[1][0] - m[0][1]) / s,
        ]
    };
    let length = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    let mut q = q.map(|c| c / length);
    if q[3] < 0.0 {
        q = q.map(|c| -c);
    }
    // sqrt(1 - bias²) is 1 in f32: only w moves.
    q[3] = q[3].max(QTANGENT_BIAS);
    if tangent[3] < 0.0 {
        q = q.map(|c| -c);
    }
    q
}

/// `x` as a normalized signed 16-bit integer: `roundEven(clamp(x, -1, 1) * 32767)`.
pub fn snorm16(x: f32) -> i16 {
    (x.clamp(-1.0, 1.0) * 32767.0).round_ties_even() as i16
}

/// `x` as a normalized signed 8-bit integer: `roundEven(clamp(x, -1, 1) * 127)`.
pub fn snorm8(x: f32) -> i8 {
    (x.clamp(-1.0, 1.0) * 127.0).round_ties_even() as i8
}

/// glTF's decoding of a normalized signed 16-bit integer.
pub(crate) fn unsnorm16(c: i16) -> f32 {
    (c as f32 / 32767.0).max(-1.0)
}

/// glTF's decoding of a normalized signed 8-bit integer.
pub(crate) fn unsnorm8(c: i8) -> f32 {
    (c as f32 / 127.0).max(-1.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tangents::angle_degrees;

    /// `count` unit frames spread over the sphere: tangents on a Fibonacci lattice, each with a
    /// unit normal orthogonal to it turned by the golden angle, w alternating.
    fn frames(count: usize) -> Vec<([f32; 4], [f32; 3])> {
        let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
        (0..count)
            .map(|i| {
                let z = 1.0 - 2.0 * (i as f64 + 0.5) / count as f64;
                let r = (1.0 - z * z).sqrt();
                let a = golden * i as f64;
                let t = glam::DVec3::new(r * a.cos(), r * a.sin(), z);
                let helper = if t.z.abs() < 0.9 {
                    glam::DVec3::Z
                } else {
                    glam::DVec3::X
                };
                let u = t.cross(helper).normalize();
                let v = t.cross(u);
                let n = u * (a * 7.0).cos() + v * (a * 7.0).sin();
                let w = if i % 2 == 0 { 1.0 } else { -1.0 };
                let t = t.as_vec3();
                ([t.x, t.y, t.z, w], n.as_vec3().to_array())
            })
            .collect()
    }

    /// The largest angles (degrees) between 200,000 frames' tangents and normals and what
    /// `format` gives back, and whether every w came back exact.
    fn round_trip_error(format: TangentFormat) -> (f64, f64, bool) {
        let (mut tangent, mut normal, mut w_exact) = (0f64, 0f64, true);
        for (t, n) in frames(200_000) {
            let (back, back_normal) = format.decode(&format.encode(t, n));
            tangent = tangent.max(angle_degrees(t, back));
            if let Some(m) = back_normal {
                normal = normal.max(angle_degrees(
                    [n[0], n[1], n[2], 0.0],
                    [m[0], m[1], m[2], 0.0],
                ));
            }
            w_exact &= back[3] == t[3];
        }
        (tangent, normal, w_exact)
    }

    #[test]
    fn round_trip_errors_are_what_the_documentation_states() {
        // (format, stated bound in degrees for the tangent and the normal): --help and the
        // README quote these.
        for (format, bound) in [
            // Float stores the tangent itself: what is left is acos's rounding near 1.
            (TangentFormat::Float, 1e-5),
            (TangentFormat::Snorm16, 0.002),
            (TangentFormat::Snorm8, 0.4),
            (TangentFormat::Octahedral16, 0.01),
            (TangentFormat::QTangent16, 0.005),
        ] {
            let (tangent, normal, w_exact) = round_trip_error(format);
            println!(
                "{}: largest tangent angle {tangent:.5} degrees, normal {normal:.5}",
                format.name()
            );
            assert!(
                tangent <= bound && normal <= bound,
                "{format:?}: {tangent}, {normal}"
            );
            if format != TangentFormat::Float {
                let worst = tangent.max(normal);
                assert!(
                    worst >= bound / 10.0,
                    "{format:?}: the bound {bound} is loose ({worst})"
                );
            }
            assert!(w_exact, "{format:?}");
        }
    }

    #[test]
    fn encoders_round_to_nearest_even_and_pack_low_half_first() {
        assert_eq!(
            (snorm16(1.0), snorm16(-1.0), snorm16(2.0)),
            (32767, -32767, 32767)
        );
        assert_eq!((snorm8(0.5), snorm8(-0.5)), (64, -64)); // 63.5 rounds to even
        assert_eq!(snorm8(1.5 / 127.0), 2);
        assert_eq!(unsnorm8(-128), -1.0);
        let t = [0.6, 0.0, -0.8, -1.0];
        assert_eq!(
            TangentFormat::Snorm16.encode(t, [0.0; 3])[..2],
            [halves(19660, 0), halves(-26214, -32767)]
        );
        assert_eq!(
            TangentFormat::Snorm8.encode(t, [0.0; 3])[0],
            u32::from_le_bytes([76, 0, (-102i8) as u8, (-127i8) as u8])
        );
        // The sign of w in the lowest bit of the second half.
        let oct = TangentFormat::Octahedral16.encode(t, [0.0; 3])[0];
        assert_eq!(oct >> 16 & 1, 1);
        assert_eq!(TangentFormat::Octahedral16.decode(&[oct]).0[3], -1.0);
        // A frame whose quaternion w would be 0 (a half turn) keeps its sign.
        let half_turn = TangentFormat::QTangent16.encode([-1.0, 0.0, 0.0, 1.0], [0.0, 0.0, -1.0]);
        assert_eq!(TangentFormat::QTangent16.decode(&half_turn[..2]).0[3], 1.0);
        assert!(TangentFormat::QTangent16.decode(&half_turn[..2]).0[0] < -0.999);
    }

    #[test]
    fn gltf_bytes_exist_only_for_gltf_types() {
        let t = [[0.0, 1.0, 0.0, 1.0]];
        let sizes = TangentFormat::ALL.map(|f| {
            f.gltf_component_type().map(|_| {
                let mut bytes = vec![0; 4 * f.words()];
                f.encode_for_gltf_into(&t, &mut bytes);
                bytes.len()
            })
        });
        assert_eq!(sizes, [Some(16), Some(8), Some(4), None, None]);
    }
}
