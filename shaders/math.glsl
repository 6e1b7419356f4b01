// The bit-exact float helpers of src/math.rs, operation for operation (`precise` keeps the
// compiler from fusing or reordering them). Included by common.glsl and final_vertices.comp.

bool finite_vector(vec3 v) { return !any(isinf(v)) && !any(isnan(v)); }

// math::dot: summed left to right.
float dot3(vec3 a, vec3 b) {
    precise float r = a.x * b.x + a.y * b.y + a.z * b.z;
    return r;
}

// math::cross.
vec3 cross3(vec3 a, vec3 b) {
    precise vec3 r = vec3(a.y * b.z - b.y * a.z, a.z * b.x - b.z * a.x, a.x * b.y - b.x * a.y);
    return r;
}

bool finite3(vec3 v) { return finite_vector(v); }

// math::max_abs.
float max_abs3(vec3 v) { return max(max(abs(v.x), abs(v.y)), abs(v.z)); }

// math::NORMALIZE_MIN and math::NORMALIZE_MAX: squared lengths normalised the short way.
#define NORMALIZE_MIN 1e-30
#define NORMALIZE_MAX 1e30

// math::normalized: v / sqrt(v . v) where v . v is in [NORMALIZE_MIN, NORMALIZE_MAX];
// otherwise divide by the largest component, then by the length; false for a zero or
// non-finite vector.
bool normalized(vec3 v, out vec3 result) {
    precise float length_squared = dot3(v, v);
    if (length_squared >= NORMALIZE_MIN && length_squared <= NORMALIZE_MAX) {
        precise vec3 r = v / sqrt(length_squared);
        result = r;
        return true;
    }
    float scale = max_abs3(v);
    if (finite3(v) && scale > 0.0) {
        precise vec3 s = v / scale;
        precise float s_squared = dot3(s, s);
        precise vec3 r = s / sqrt(s_squared);
        result = r;
        return true;
    }
    result = vec3(0.0);
    return false;
}


// math::fallback_tangent (Duff et al. 2017).
vec3 fallback_tangent(vec3 n) {
    float sign = n.z >= 0.0 ? 1.0 : -1.0;
    precise float a = -1.0 / (sign + n.z);
    precise float b = n.x * n.y * a;
    precise vec3 r = vec3(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x);
    return r;
}
