#version 460
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

// Pass 2, one invocation per vertex: gathers the faces around the vertex in adjacency order,
// sums t per orientation group, Gram-Schmidt against the normal, fallback where needed, and
// flags mirror-seam vertices for the split scan. CPU twin: lengyel::vertex_slots.

// lengyel::orthonormal_tangent: |w| = 2 marks the fallback.
vec4 orthonormal_tangent(vec3 n, vec3 sum, float w) {
    float scale = max_abs3(sum);
    if (finite3(sum) && scale > 0.0) {
        precise vec3 s = divide3(sum, scale);
        precise vec3 once = s - n * dot3(n, s);
        precise vec3 projected = once - n * dot3(n, once);
        precise float length_squared = dot3(projected, projected);
        precise float threshold = dot3(s, s) * VANISHING;
        if (length_squared > threshold) {
            precise vec3 t = divide3(projected, square_root(length_squared));
            return vec4(t, w);
        }
    }
    return vec4(fallback_tangent(n), 2.0 * w);
}

void main() {
    uint item = gl_GlobalInvocationID.x;
    if (item >= params.count) {
        return;
    }
    uint v = params.base + item;
    vec3 n = unit_normal(v);
    precise vec3 sum_plus = vec3(0.0);
    precise vec3 sum_minus = vec3(0.0);
    bool has_plus = false;
    bool has_minus = false;
    uint end = adjacency_offset(v + 1u);
    for (uint i = adjacency_offset(v); i < end; i++) {
        uint face = adjacency_corner(i) / 3u;
        vec3 t = face_record(face).xyz;
        if (face_orientation(face) > 0.0) {
            has_plus = true;
            sum_plus += t;
        } else {
            has_minus = true;
            sum_minus += t;
        }
    }
    if (!has_plus && !has_minus) {
        has_plus = true;
    }
    write_vec(VERTEX_SCRATCH, SLOTS() + 8u * v, has_plus ? orthonormal_tangent(n, sum_plus, 1.0) : vec4(0.0), 4u);
    write_vec(VERTEX_SCRATCH, SLOTS() + 8u * v + 4u, has_minus ? orthonormal_tangent(n, sum_minus, -1.0) : vec4(0.0), 4u);
    vertex_scratch_write(PREFIX() + v, (has_plus && has_minus) ? 1u : 0u);
}
