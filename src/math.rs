//! The scalar and vector helpers both CPU algorithms use, written so that the shaders can do
//! the same IEEE operations in the same order (each names its GLSL twin).

use crate::lanes::{Lanes, Lanes3};
use glam::Vec3;

/// `a · b`, summed left to right; `face_frames.comp` has the same `dot3`.
#[inline]
pub(crate) fn dot(a: Vec3, b: Vec3) -> f32 {
    a.x * b.x + a.y * b.y + a.z * b.z
}

/// `a × b`; `face_frames.comp` has the same `cross3`.
#[inline]
pub(crate) fn cross(a: Vec3, b: Vec3) -> Vec3 {
    Vec3::new(
        a.y * b.z - b.y * a.z,
        a.z * b.x - b.z * a.x,
        a.x * b.y - b.x * a.y,
    )
}

/// Duff et al.'s branchless orthonormal-basis tangent for unit `n` (see the module docs).
/// GPU twin: `fallback_tangent` in `shaders/vertex_frames.comp`.
pub fn fallback_tangent(n: Vec3) -> Vec3 {
    let sign = if n.z >= 0.0 { 1.0f32 } else { -1.0 };
    let a = -1.0 / (sign + n.z);
    let b = n.x * n.y * a;
    Vec3::new(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x)
}

/// The largest absolute component; `max_abs3` in `shaders/common.glsl`.
#[inline]
pub(crate) fn max_abs(v: Vec3) -> f32 {
    v.x.abs().max(v.y.abs()).max(v.z.abs())
}

/// `v` times the power of two that brings its largest component below 1 and (unless it is
/// subnormal) to at least 0.5: exact, so it changes no direction and no bit of a comparison
/// between such vectors; zero and non-finite vectors are returned as they are.
/// GPU twin: `power_of_two_scaled` in `shaders/math.glsl`.
pub(crate) fn power_of_two_scaled(v: Vec3) -> Vec3 {
    let largest = max_abs(v);
    if !(largest > 0.0 && largest.is_finite()) {
        return v;
    }
    let exponent = ((largest.to_bits() >> 23) & 0xFF) as i32;
    let shift = 126 - exponent;
    let half = shift >> 1;
    // 2^k for k in [-64, 63] (shift is in [-128, 126]): two normal powers of two.
    let power = |k: i32| f32::from_bits(((k + 127) as u32) << 23);
    v * power(half) * power(shift - half)
}

/// A projection onto a tangent plane *vanishes* when its squared length is at most this share of
/// its vector's: shorter than `2^-16` of it, within 0.0009 degrees of the normal. What is left
/// of such a vector is rounding, whose direction a device's division or square root (a few ULP
/// from IEEE's, as Vulkan allows) decides, so both algorithms treat it as zero. `VANISHING` in
/// `shaders/math.glsl`.
pub(crate) const VANISHING: f32 = 1.0 / 4_294_967_296.0;

/// Squared lengths in `[NORMALIZE_MIN, NORMALIZE_MAX]` normalise as `v / sqrt(v · v)`:
/// inside it no square underflows or overflows enough to matter (the length is at least 1e-15
/// and at most 1e15). `NORMALIZE_MIN` and `NORMALIZE_MAX` in `shaders/math.glsl`.
pub(crate) const NORMALIZE_MIN: f32 = 1e-30;
/// The upper end of the squared lengths [`normalized`] takes the short way.
pub(crate) const NORMALIZE_MAX: f32 = 1e30;

/// `v` normalised; `None` for a zero or non-finite `v` (a sum of huge face normals can overflow
/// to infinity or NaN). One square root and three divisions, `v / sqrt(v · v)`, where `v · v`
/// is in `[NORMALIZE_MIN, NORMALIZE_MAX]` (a division, not a multiplication by the reciprocal,
/// so that an axis-aligned vector gives exactly the unit axis: `sqrt(x · x)` is `|x|` in IEEE
/// arithmetic); outside it `v`
/// is first divided by its largest component, `s / sqrt(s · s)` with `s = v / max_abs(v)`, so
/// that tiny or huge vectors normalise without underflow or overflow. Every step is a correctly
/// rounded IEEE operation. `normalized` in `shaders/math.glsl`; `normalized_lanes` eight at a
/// time.
pub fn normalized(v: Vec3) -> Option<Vec3> {
    let length_squared = dot(v, v);
    if (NORMALIZE_MIN..=NORMALIZE_MAX).contains(&length_squared) {
        return Some(v / length_squared.sqrt());
    }
    let scale = max_abs(v);
    if v.is_finite() && scale > 0.0 {
        let s = v / scale;
        Some(s / dot(s, s).sqrt())
    } else {
        None
    }
}

/// [`normalized`] of eight vectors at once, with the same bits lane by lane: the unit vectors,
/// and the mask of the lanes that have one (the others hold rounding garbage). The scaled form
/// is computed only when some lane needs it.
#[inline(always)]
pub(crate) fn normalized_lanes<L: Lanes>(v: Lanes3<L>) -> (Lanes3<L>, L) {
    let length_squared = v.dot(v);
    let short = length_squared.simd_ge(L::splat(NORMALIZE_MIN))
        & length_squared.simd_le(L::splat(NORMALIZE_MAX));
    let unit = v / length_squared.sqrt();
    if short.all() {
        return (unit, short);
    }
    let scale = v.max_abs();
    let scaled = v.finite() & scale.simd_gt(L::splat(0.0));
    let s = v / scale;
    let unit = Lanes3::select(short, unit, s / s.dot(s).sqrt());
    (unit, short | scaled)
}
