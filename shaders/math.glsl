// The bit-exact float helpers of src/math.rs, operation for operation (`precise` keeps the
// compiler from fusing or reordering them). Included by common.glsl and final_vertices.comp.

bool finite_vector(vec3 v) { return !any(isinf(v)) && !any(isnan(v)); }

// Division and square root, the only operations here that Vulkan lets a device round loosely
// (OpFDiv within 2.5 ULP, sqrt as 1 / inversesqrt), so every pass divides and takes roots
// through these. SIMULATED_GPU_ULPS (specialisation constant 10, 0 unless a test asks) moves each
// result by a deterministic pseudo-random whole number of ULP in [-N, N], as such a device may:
// `TBN_SIMULATE_GPU_ULPS` on lavapipe. At 0 the branch is compiled out and the results are IEEE's.
layout(constant_id = 10) const uint SIMULATED_GPU_ULPS = 0u;

// The simulation's pseudo-random word for one operation (a murmur3 finaliser).
uint simulation_hash(uint a, uint b, uint r) {
    uint h = (a * 0x9E3779B1u) ^ (b * 0x85EBCA77u) ^ r;
    h ^= h >> 16;
    h *= 0x85EBCA6Bu;
    h ^= h >> 13;
    h *= 0xC2B2AE35u;
    h ^= h >> 16;
    return h;
}

// r, the correctly rounded result of an operation on a and b, moved by up to SIMULATED_GPU_ULPS
// ULP toward or away from zero (zero, infinite and NaN results, and moves that would change the
// sign or leave the finite range, are kept).
float simulated(float r, float a, float b) {
    if (SIMULATED_GPU_ULPS == 0u || r == 0.0 || isinf(r) || isnan(r)) {
        return r;
    }
    uint bits = floatBitsToUint(r);
    uint h = simulation_hash(floatBitsToUint(a), floatBitsToUint(b), bits);
    int offset = int(h % (2u * SIMULATED_GPU_ULPS + 1u)) - int(SIMULATED_GPU_ULPS);
    int magnitude = int(bits & 0x7FFFFFFFu) + offset;
    if (magnitude <= 0 || magnitude >= 0x7F800000) {
        return r;
    }
    return uintBitsToFloat((bits & 0x80000000u) | uint(magnitude));
}

float divide(float a, float b) {
    precise float r = a / b;
    return simulated(r, a, b);
}

vec3 divide3(vec3 v, float d) { return vec3(divide(v.x, d), divide(v.y, d), divide(v.z, d)); }

vec4 divide4(vec4 v, float d) {
    return vec4(divide(v.x, d), divide(v.y, d), divide(v.z, d), divide(v.w, d));
}

float square_root(float x) {
    precise float r = sqrt(x);
    return simulated(r, x, 0.0);
}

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

// math::power_of_two_scaled: v times the power of two that brings its largest component
// below 1 (exact).
vec3 power_of_two_scaled(vec3 v) {
    float largest = max_abs3(v);
    if (!(largest > 0.0) || isinf(largest) || isnan(largest)) {
        return v;
    }
    int exponent = int((floatBitsToUint(largest) >> 23) & 0xFFu);
    int shift = 126 - exponent;
    int half_shift = shift >> 1;
    float low = uintBitsToFloat(uint(half_shift + 127) << 23);
    float high = uintBitsToFloat(uint(shift - half_shift + 127) << 23);
    precise vec3 r = v * low * high;
    return r;
}

// math::VANISHING, 2^-32: a projection with at most this share of its vector's squared length
// is zero.
#define VANISHING 2.3283064365386963e-10

// math::NORMALIZE_MIN and math::NORMALIZE_MAX: squared lengths normalised the short way.
#define NORMALIZE_MIN 1e-30
#define NORMALIZE_MAX 1e30

// math::normalized: v / sqrt(v . v) where v . v is in [NORMALIZE_MIN, NORMALIZE_MAX];
// otherwise divide by the largest component, then by the length; false for a zero or
// non-finite vector.
bool normalized(vec3 v, out vec3 result) {
    precise float length_squared = dot3(v, v);
    if (length_squared >= NORMALIZE_MIN && length_squared <= NORMALIZE_MAX) {
        precise vec3 r = divide3(v, square_root(length_squared));
        result = r;
        return true;
    }
    float scale = max_abs3(v);
    if (finite3(v) && scale > 0.0) {
        precise vec3 s = divide3(v, scale);
        precise float s_squared = dot3(s, s);
        precise vec3 r = divide3(s, square_root(s_squared));
        result = r;
        return true;
    }
    result = vec3(0.0);
    return false;
}


// math::fallback_tangent (Duff et al. 2017).
vec3 fallback_tangent(vec3 n) {
    float sign = n.z >= 0.0 ? 1.0 : -1.0;
    precise float denominator = sign + n.z;
    precise float a = divide(-1.0, denominator);
    precise float b = n.x * n.y * a;
    precise vec3 r = vec3(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x);
    return r;
}
