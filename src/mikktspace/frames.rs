//! The per-corner vector math of step 5: projection onto the tangent plane, a face's weighted
//! contribution, the final normalisation and the arc cosine the GPU computes bit for bit.

#[cfg(test)]
use super::faces::FaceInfo;
use crate::math::{dot, max_abs, normalized, power_of_two_scaled, VANISHING};
#[cfg(test)]
use crate::math::{NORMALIZE_MAX, NORMALIZE_MIN};
#[cfg(test)]
use crate::view::Attribute;
use glam::{Vec3, Vec4};

/// Step 5's output for one corner: its group's tangent and the group word
/// (id in [`GROUP_ID`], plus [`W_NEGATIVE`] and [`FALLBACK`]).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub(crate) struct CornerFrame {
    /// Unit tangent, orthogonal to the vertex normal.
    pub t: [f32; 3],
    /// Group id and flags.
    pub group: u32,
}

/// `o` projected onto the plane of normal `n` (of any length), up to a positive factor:
/// `o (n · n) - n (n · o)` after scaling both by powers of two, then scaled again. Only
/// additions, subtractions and multiplications, each correctly rounded on every conformant
/// Vulkan device, so a decision read from it is the same on all of them.
/// GPU twin: `exact_projection` in `shaders/mikk_common.glsl`.
pub(crate) fn exact_projection(n: Vec3, o: Vec3) -> Vec3 {
    let (n, o) = (power_of_two_scaled(n), power_of_two_scaled(o));
    power_of_two_scaled(o * dot(n, n) - n * dot(n, o))
}

/// `1 - 2^-22`: the squared cosine from which [`opposite`] calls two directions opposite.
pub(crate) const OPPOSITE_COSINE_SQUARED: f32 = 1.0 - 1.0 / 4_194_304.0;

/// MikkTSpace's "exactly opposite" (its 180-degree threshold, `dot > -1` between unit vectors,
/// whose answer moves with the last bit of a division or square root) as a rule over two
/// [`exact_projection`]s: `a · b < 0` and `(a · b)^2 >= (1 - 2^-22) (a · a)(b · b)`, within
/// about 0.03 degrees of opposite, where MikkTSpace's unit vectors reach `-1` by rounding.
/// GPU twin: `opposite` in `shaders/mikk_common.glsl`.
pub(crate) fn opposite(a: Vec3, b: Vec3) -> bool {
    let d = dot(a, b);
    d < 0.0 && d * d >= OPPOSITE_COSINE_SQUARED * (dot(a, a) * dot(b, b))
}

/// `v` projected onto the plane of unit `n` and normalised; zero where the projection vanishes
/// ([`VANISHING`]). GPU twin: `project` in `shaders/mikk_common.glsl`.
#[cfg(test)]
pub(crate) fn project(n: Vec3, v: Vec3) -> Vec3 {
    direction_longer_than(n, v, VANISHING)
}

/// `v` projected onto the plane of unit `n` and normalised where the projection's squared
/// length is more than `share` of `v`'s, else zero.
#[cfg(test)]
fn direction_longer_than(n: Vec3, v: Vec3, share: f32) -> Vec3 {
    let projected = v - n * dot(n, v);
    if dot(projected, projected) > dot(v, v) * share {
        normalized(projected).unwrap_or(Vec3::ZERO)
    } else {
        Vec3::ZERO
    }
}

/// A projection onto the tangent plane is *steady* when its squared length is more than this
/// share of its vector's (longer than 1/64 of it): the last bits of a device's division and
/// square root, in the unit normal and the unit face vector, then turn its direction by at most
/// about 1e-5 radians, far inside the simple-group margin ([`super::groups::SIMPLE_MARGIN`]).
/// `STEADY` in `shaders/mikk_common.glsl`.
pub(crate) const STEADY: f32 = 1.0 / 4096.0;

/// `v` projected onto the plane of unit `n` and normalised where the projection is steady
/// ([`STEADY`]), else zero: the direction the simple-group test reads, which a short projection
/// (a face tangent near the normal) would let the device's rounding turn. GPU twin:
/// `steady_direction` in `shaders/mikk_common.glsl`.
#[cfg(test)]
pub(crate) fn steady_direction(n: Vec3, v: Vec3) -> Vec3 {
    direction_longer_than(n, v, STEADY)
}

/// The angle-weighted, projected tangent of face `face`'s corner `k` at normal `n` (xyz) and
/// the angle (w). GPU twin: `corner_contribution` in `shaders/mikk_common.glsl`.
#[cfg(test)]
pub(crate) fn corner_contribution(
    positions: impl Attribute<3>,
    indices: &[u32],
    info: &FaceInfo,
    n: Vec3,
    face: usize,
    k: usize,
) -> Vec4 {
    let project = |v: Vec3| project(n, v);
    let position = |j: usize| Vec3::from(positions.at(indices[face * 3 + j] as usize));
    let p1 = position(k);
    let cos = corner_cosine(n, position((k + 2) % 3) - p1, position((k + 1) % 3) - p1);
    let cos = if cos.is_nan() {
        0.0
    } else {
        cos.clamp(-1.0, 1.0)
    };
    let angle = arc_cosine(cos);
    (project(Vec3::from(info.os)) * angle).extend(angle)
}

/// The cosine of the angle between edges `e1` and `e2` projected onto the plane of unit `n`:
/// `p1 · p2 * (1 / sqrt((p1 · p1)(p2 · p2)))` from the unnormalised projections where that
/// product lies in `[NORMALIZE_MIN, NORMALIZE_MAX]` (one square root and one division instead of
/// two normalisations), else the dot product of the normalised projections; 0 (a right angle,
/// as MikkTSpace's zero vectors give) where either projection vanishes ([`VANISHING`]).
/// Unclamped; NaN stays NaN. GPU twin: `corner_cosine` in `shaders/mikk_common.glsl`.
#[cfg(test)]
pub(crate) fn corner_cosine(n: Vec3, e1: Vec3, e2: Vec3) -> f32 {
    let p1 = e1 - n * dot(n, e1);
    let p2 = e2 - n * dot(n, e2);
    if dot(p1, p1) <= dot(e1, e1) * VANISHING || dot(p2, p2) <= dot(e2, e2) * VANISHING {
        return 0.0;
    }
    let product = dot(p1, p1) * dot(p2, p2);
    if (NORMALIZE_MIN..=NORMALIZE_MAX).contains(&product) {
        dot(p1, p2) * (1.0 / product.sqrt())
    } else {
        let unit = |p: Vec3| normalized(p).unwrap_or(p);
        dot(unit(p1), unit(p2))
    }
}

/// A group's sum is *cancelled* when its length is below this share of the summed angles: the
/// direction left is rounding noise, and the fallback is used instead.
pub(crate) const CANCELLED: f32 = 1e-4;

/// The unit tangent from a group's summed contributions (xyz) and angles (w): re-projected onto
/// the tangent plane, or `None` when the sum is zero, cancelled or parallel to `n`.
/// GPU twin: `final_tangent` in `shaders/mikk_common.glsl`.
pub(crate) fn final_tangent(n: Vec3, sum: Vec4) -> Option<Vec3> {
    let t = sum.truncate();
    let scale = max_abs(t);
    if !(t.is_finite() && scale > 0.0 && scale > CANCELLED * sum.w) {
        return None;
    }
    let s = t / scale;
    let projected = s - n * dot(n, s);
    if dot(projected, projected) > dot(s, s) * VANISHING {
        normalized(projected)
    } else {
        None
    }
}

/// The polynomial of [`arc_cosine`], as published (a0 is 1.5707963050, not pi / 2).
#[allow(clippy::approx_constant)]
pub(super) const ARC_COSINE_COEFFICIENTS: [f32; 8] = [
    1.570_796_3,
    -0.214_598_8,
    0.088_978_99,
    -0.050_174_303,
    0.030_891_88,
    -0.017_088_126,
    0.006_670_09,
    -0.001_262_491_1,
];

/// `acos(x)` for `x` in `[-1, 1]` from Abramowitz and Stegun 4.4.46 (error under 2e-8 before
/// rounding): `sqrt(1 - |x|)` times a degree-7 polynomial, reflected for negative `x`. Plain
/// `f32` operations only, so the GPU (`arc_cosine` in `shaders/mikk_common.glsl`) computes the
/// same bits where its `sqrt` is correctly rounded (lavapipe), instead of its own `acos`.
#[cfg(test)]
pub(crate) fn arc_cosine(x: f32) -> f32 {
    const A: [f32; 8] = ARC_COSINE_COEFFICIENTS;
    let a = x.abs();
    let mut p = A[7];
    for k in (0..7).rev() {
        p = p * a + A[k];
    }
    let r = (1.0 - a).sqrt() * p;
    if x < 0.0 {
        std::f32::consts::PI - r
    } else {
        r
    }
}
