//! The scalar and vector helpers both CPU algorithms use, written so that the shaders can do
//! the same IEEE operations in the same order (each names its GLSL twin).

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

/// `v` divided by its largest component first, so that tiny or huge vectors normalise without
/// underflow or overflow: `s / sqrt(s · s)` with `s = v / max_abs(v)`; `None` for a zero or
/// non-finite `v` (a sum of huge face normals can overflow to infinity or NaN). `normalized` in `shaders/common.glsl`.
pub fn normalized(v: Vec3) -> Option<Vec3> {
    let scale = max_abs(v);
    if v.is_finite() && scale > 0.0 {
        let s = v / scale;
        Some(s / dot(s, s).sqrt())
    } else {
        None
    }
}
