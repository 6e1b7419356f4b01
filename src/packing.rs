//! How tangents are stored: 32-bit floats, or the normalized integers KHR_mesh_quantization
//! allows for `TANGENT` (signed 16- or 8-bit). The encoders are the specification of the stored
//! bits: each component clamped to [-1, 1], scaled by the type's maximum and rounded to the
//! nearest integer, ties to even (what GLSL's `roundEven` does); the decoders are glTF's
//! `max(c / max, -1)`. `w` is ±1, so it is stored exactly.

/// The stored type of a tangent's components.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
pub enum TangentFormat {
    /// 32-bit floats, 16 bytes per tangent (glTF's core type).
    #[default]
    Float,
    /// Normalized signed 16-bit integers, 8 bytes per tangent (KHR_mesh_quantization).
    Snorm16,
    /// Normalized signed 8-bit integers, 4 bytes per tangent (KHR_mesh_quantization).
    Snorm8,
}

impl TangentFormat {
    /// The name used on the command line.
    pub fn name(self) -> &'static str {
        match self {
            TangentFormat::Float => "float",
            TangentFormat::Snorm16 => "snorm16",
            TangentFormat::Snorm8 => "snorm8",
        }
    }

    /// Bytes per stored tangent.
    pub fn size(self) -> usize {
        match self {
            TangentFormat::Float => 16,
            TangentFormat::Snorm16 => 8,
            TangentFormat::Snorm8 => 4,
        }
    }

    /// glTF's componentType of the format (5126 float, 5122 short, 5120 byte).
    pub fn component_type(self) -> u32 {
        match self {
            TangentFormat::Float => 5126,
            TangentFormat::Snorm16 => 5122,
            TangentFormat::Snorm8 => 5120,
        }
    }

    /// The tangents as stored, little-endian, [`TangentFormat::size`] bytes each.
    pub fn encode(self, tangents: &[[f32; 4]]) -> Vec<u8> {
        match self {
            TangentFormat::Float => bytemuck::cast_slice(tangents).to_vec(),
            TangentFormat::Snorm16 => tangents
                .iter()
                .flat_map(|t| t.map(snorm16))
                .flat_map(i16::to_le_bytes)
                .collect(),
            TangentFormat::Snorm8 => tangents
                .iter()
                .flat_map(|t| t.map(snorm8))
                .map(|c| c as u8)
                .collect(),
        }
    }

    /// The tangents [`TangentFormat::encode`] stored, as a reader decodes them.
    pub fn decode(self, bytes: &[u8]) -> Vec<[f32; 4]> {
        bytes
            .chunks_exact(self.size())
            .map(|t| {
                std::array::from_fn(|k| match self {
                    TangentFormat::Float => {
                        f32::from_le_bytes([t[4 * k], t[4 * k + 1], t[4 * k + 2], t[4 * k + 3]])
                    }
                    TangentFormat::Snorm16 => {
                        unsnorm16(i16::from_le_bytes([t[2 * k], t[2 * k + 1]]))
                    }
                    TangentFormat::Snorm8 => unsnorm8(t[k] as i8),
                })
            })
            .collect()
    }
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
pub fn unsnorm16(c: i16) -> f32 {
    (c as f32 / 32767.0).max(-1.0)
}

/// glTF's decoding of a normalized signed 8-bit integer.
pub fn unsnorm8(c: i8) -> f32 {
    (c as f32 / 127.0).max(-1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The largest angle (degrees) between a unit tangent and its stored form, over `count`
    /// directions spread evenly on the sphere (a Fibonacci lattice), and whether every w came
    /// back exact.
    fn round_trip_error(format: TangentFormat, count: usize) -> (f64, bool) {
        let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
        let tangents: Vec<[f32; 4]> = (0..count)
            .map(|i| {
                let z = 1.0 - 2.0 * (i as f64 + 0.5) / count as f64;
                let r = (1.0 - z * z).sqrt();
                let a = golden * i as f64;
                let w = if i % 2 == 0 { 1.0 } else { -1.0 };
                [(r * a.cos()) as f32, (r * a.sin()) as f32, z as f32, w]
            })
            .collect();
        let decoded = format.decode(&format.encode(&tangents));
        let worst = tangents
            .iter()
            .zip(&decoded)
            .map(|(&a, &b)| crate::tangents::angle_degrees(a, b))
            .fold(0.0, f64::max);
        (
            worst,
            tangents.iter().zip(&decoded).all(|(a, b)| a[3] == b[3]),
        )
    }

    #[test]
    fn round_trip_errors_are_what_the_documentation_states() {
        // (format, stated bound in degrees): --help and the README quote these.
        for (format, bound) in [
            // Float stores the tangent itself: what is left is acos's rounding near 1.
            (TangentFormat::Float, 1e-5),
            (TangentFormat::Snorm16, 0.002),
            (TangentFormat::Snorm8, 0.4),
        ] {
            let (worst, w_exact) = round_trip_error(format, 200_000);
            println!("{}: largest angle {worst:.5} degrees", format.name());
            assert!(worst <= bound, "{format:?}: {worst} degrees");
            if format != TangentFormat::Float {
                assert!(
                    worst >= bound / 4.0,
                    "{format:?}: the bound {bound} is loose ({worst})"
                );
            }
            assert!(w_exact, "{format:?}");
        }
    }

    #[test]
    fn encoders_round_to_nearest_even_and_w_is_exact() {
        assert_eq!(
            (snorm16(1.0), snorm16(-1.0), snorm16(2.0)),
            (32767, -32767, 32767)
        );
        assert_eq!((snorm8(0.5), snorm8(-0.5)), (64, -64)); // 63.5 rounds to even
        assert_eq!(snorm8(1.5 / 127.0), 2);
        assert_eq!(unsnorm8(-128), -1.0);
        for format in [
            TangentFormat::Float,
            TangentFormat::Snorm16,
            TangentFormat::Snorm8,
        ] {
            let tangents = [[0.6, 0.0, -0.8, 1.0], [0.0, -1.0, 0.0, -1.0]];
            let bytes = format.encode(&tangents);
            assert_eq!(bytes.len(), 2 * format.size());
            let decoded = format.decode(&bytes);
            assert_eq!(decoded[0][3], 1.0);
            assert_eq!(decoded[1], [0.0, -1.0, 0.0, -1.0], "{format:?}");
        }
    }
}
