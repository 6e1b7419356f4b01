//! Step 1: Lengyel's frame of each face and the face's orientation.

use crate::math::{cross, dot, power_of_two_scaled, VANISHING};
use crate::view::Attribute;
use glam::{Mat3, Vec2, Vec3};

/// A face's normal sum `n̄` (of three unit normals) with a squared length at most this, `2^-12`,
/// has cancelled: its direction is the rounding of its normals, and the face has no orientation
/// of its own. `CANCELLED_NORMALS` in `shaders/face_frames.comp`.
const CANCELLED_NORMALS: f32 = 1.0 / 4096.0;

/// The squared lengths of `t` and `b` for which [`face_record`]'s tie test reads them as they
/// are, `[2^-30, 2^30]`: `LENGTHS_MIN` and `LENGTHS_MAX` in `shaders/face_frames.comp`.
const LENGTHS_MIN: f32 = 1.0 / 1_073_741_824.0;
/// See [`LENGTHS_MIN`].
const LENGTHS_MAX: f32 = 1_073_741_824.0;

/// Lengyel's per-face frame: tangent, bitangent, (unnormalised) normal and the UV determinant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct FaceFrame {
    /// Lengyel's tangent `(p t2 - q t1) / det`.
    pub(crate) t: Vec3,
    /// Lengyel's bitangent `(q s1 - p s2) / det`.
    pub(crate) b: Vec3,
    /// `p t2 - q t1`: the tangent before the division.
    pub(crate) t_numerator: Vec3,
    /// `q s1 - p s2`: the bitangent before the division.
    pub(crate) b_numerator: Vec3,
    /// The unnormalised face normal `p × q`.
    pub(crate) n: Vec3,
    /// The UV determinant `s1 t2 - s2 t1`.
    pub(crate) det: f32,
}

impl FaceFrame {
    /// Lengyel's tangent-space matrix, rows `t`, `n`, `b` (in that order): multiplying a world
    /// vector by it (`matrix * v`) gives the vector in tangent space.
    #[cfg(test)]
    pub(crate) fn tangent_space_matrix(&self) -> Mat3 {
        rows_to_matrix(self.t, self.n, self.b)
    }
}

/// A matrix whose rows are `r0`, `r1`, `r2` (glam stores columns, hence the transpose).
fn rows_to_matrix(r0: Vec3, r1: Vec3, r2: Vec3) -> Mat3 {
    Mat3::from_cols(r0, r1, r2).transpose()
}

/// The per-vertex tangent-space matrix with rows `t`, `n`, `b`, where `b = cross(n, t) * w`
/// (the glTF bitangent) from a unit normal and a `TANGENT` value `[x, y, z, w]`.
pub fn vertex_tangent_space_matrix(normal: [f32; 3], tangent: [f32; 4]) -> Mat3 {
    let n = Vec3::from(normal);
    let t = Vec3::new(tangent[0], tangent[1], tangent[2]);
    rows_to_matrix(t, n, cross(n, t) * tangent[3])
}

/// Lengyel's formula for one triangle (corners in counter-clockwise order).
pub(crate) fn face_frame(v: [Vec3; 3], uv: [Vec2; 3]) -> FaceFrame {
    let p = v[1] - v[0];
    let q = v[2] - v[0];
    let n = cross(p, q);
    let s1 = uv[1].x - uv[0].x;
    let t1 = uv[1].y - uv[0].y;
    let s2 = uv[2].x - uv[0].x;
    let t2 = uv[2].y - uv[0].y;
    let det = s1 * t2 - s2 * t1;
    let (t_numerator, b_numerator) = (p * t2 - q * t1, q * s1 - p * s2);
    FaceFrame {
        t: t_numerator / det,
        b: b_numerator / det,
        t_numerator,
        b_numerator,
        n,
        det,
    }
}

/// Pass 1's output for one face. GPU twin: `FaceRecord` in `shaders/face_frames.comp`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub(crate) struct FaceRecord {
    /// Lengyel's `t`, or zero for a degenerate face.
    pub t: [f32; 3],
    /// +1 or -1 (the face's `w`), 0 for a degenerate face.
    pub orientation: f32,
}

/// Step 1 for face `face` of a validated mesh with unit `normals`.
pub(crate) fn face_record(
    positions: impl Attribute<3>,
    uvs: impl Attribute<2>,
    normals: &[[f32; 3]],
    indices: &[u32],
    face: usize,
) -> FaceRecord {
    let corner = [0, 1, 2].map(|k| indices[face * 3 + k] as usize);
    let frame = face_frame(
        corner.map(|i| Vec3::from(positions.at(i))),
        corner.map(|i| Vec2::from(uvs.at(i))),
    );
    let normal_sum = Vec3::from(normals[corner[0]])
        + Vec3::from(normals[corner[1]])
        + Vec3::from(normals[corner[2]]);
    // The sign of `(n̄ × t) · b`; a triple product within VANISHING of zero is a tie, which a
    // few ULP in `t` and `b` (a device's division) cannot leave, and so is a normal sum shorter
    // than 1/64 (three unit normals that cancel), whose direction the normals' last bits decide.
    // Where `t · t` or `b · b` is outside [2^-30, 2^30] the products could under- or overflow:
    // the numerators scaled by powers of two (the same signs, `det²` being positive) stand in.
    let in_range = |x: f32| (LENGTHS_MIN..=LENGTHS_MAX).contains(&x);
    let (t, b) = if in_range(dot(frame.t, frame.t)) && in_range(dot(frame.b, frame.b)) {
        (frame.t, frame.b)
    } else {
        (
            power_of_two_scaled(frame.t_numerator),
            power_of_two_scaled(frame.b_numerator),
        )
    };
    let handedness = dot(cross(normal_sum, t), b);
    let lengths = dot(normal_sum, normal_sum) * (dot(t, t) * dot(b, b));
    let usable = frame.det != 0.0
        && frame.n != Vec3::ZERO
        && frame.t.is_finite()
        && frame.b.is_finite()
        && handedness.is_finite()
        && handedness * handedness > VANISHING * lengths
        && dot(normal_sum, normal_sum) > CANCELLED_NORMALS;
    if usable {
        FaceRecord {
            t: frame.t.to_array(),
            orientation: if handedness > 0.0 { 1.0 } else { -1.0 },
        }
    } else {
        FaceRecord {
            t: [0.0; 3],
            orientation: 0.0,
        }
    }
}
