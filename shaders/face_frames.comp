#version 460
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

// lengyel::CANCELLED_NORMALS, 2^-12.
#define CANCELLED_NORMALS 0.000244140625
// lengyel::LENGTHS_MIN and LENGTHS_MAX, 2^-30 and 2^30.
#define LENGTHS_MIN 9.313225746154785e-10
#define LENGTHS_MAX 1073741824.0

// Pass 1, one invocation per face: the seed's frame and the face's orientation.
// CPU twin: lengyel::face_record.
void main() {
    uint item = gl_GlobalInvocationID.x;
    if (item >= params.count) {
        return;
    }
    uint face = params.base + item;
    uint i0 = corner_vertex(3u * face);
    uint i1 = corner_vertex(3u * face + 1u);
    uint i2 = corner_vertex(3u * face + 2u);
    vec3 v0 = vertex_position(i0);
    vec3 v1 = vertex_position(i1);
    vec3 v2 = vertex_position(i2);
    vec2 w0 = vertex_uv(i0);
    vec2 w1 = vertex_uv(i1);
    vec2 w2 = vertex_uv(i2);

    precise vec3 p = v1 - v0;
    precise vec3 q = v2 - v0;
    precise vec3 n = cross3(p, q);
    precise float s1 = w1.x - w0.x;
    precise float t1 = w1.y - w0.y;
    precise float s2 = w2.x - w0.x;
    precise float t2 = w2.y - w0.y;
    precise float det = s1 * t2 - s2 * t1;
    precise vec3 t_scaled = p * t2 - q * t1;
    precise vec3 b_scaled = q * s1 - p * s2;
    precise vec3 t = divide3(t_scaled, det);
    precise vec3 b = divide3(b_scaled, det);
    precise vec3 normal_sum = unit_normal(i0) + unit_normal(i1) + unit_normal(i2);
    // lengyel::face_record: the sign of the triple product, a vanishing one a tie; the
    // numerators scaled by powers of two where t . t or b . b is out of range.
    precise float tt = dot3(t, t);
    precise float bb = dot3(b, b);
    bool in_range = tt >= LENGTHS_MIN && tt <= LENGTHS_MAX && bb >= LENGTHS_MIN && bb <= LENGTHS_MAX;
    vec3 t_exact = in_range ? t : power_of_two_scaled(t_scaled);
    vec3 b_exact = in_range ? b : power_of_two_scaled(b_scaled);
    precise float handedness = dot3(cross3(normal_sum, t_exact), b_exact);
    precise float lengths = dot3(normal_sum, normal_sum) * (dot3(t_exact, t_exact) * dot3(b_exact, b_exact));
    precise float square = handedness * handedness;
    precise float limit = VANISHING * lengths;

    bool usable = det != 0.0 && n != vec3(0.0) && finite3(t) && finite3(b)
        && !isinf(handedness) && !isnan(handedness) && square > limit
        && dot3(normal_sum, normal_sum) > CANCELLED_NORMALS;
    write_vec(FACE_SCRATCH, RECORDS() + 4u * face, usable ? vec4(t, handedness > 0.0 ? 1.0 : -1.0) : vec4(0.0), 4u);
}
