#version 460
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

// The input check, first of all passes, one invocation per corner and per vertex: what
// `Mesh::validate` refuses on the CPU. Each report keeps the first offender (an atomic maximum
// of its complement, so the lowest corner or vertex wins whatever the order); count_corners
// copies the reports into the info header. The passes themselves read clamped indices and
// zeroed non-finite vectors (common.glsl), so bad input is reported, never out of bounds.
void main() {
    uint item = gl_GlobalInvocationID.x;
    if (item >= params.count) {
        return;
    }
    uint i = params.base + item;
    if (i < 3u * params.faces && stored_index(i) >= params.vertices) {
        vertex_scratch_max(PROBLEMS(), ~i);
    }
    if (i < params.vertices) {
        if (!finite_vector(stored_position(i))) {
            vertex_scratch_max(PROBLEMS() + 1u, ~i);
        }
        if (!finite_vector(vec3(stored_uv(i), 0.0))) {
            vertex_scratch_max(PROBLEMS() + 2u, ~i);
        }
        if (!finite_vector(stored_normal(i))) {
            vertex_scratch_max(PROBLEMS() + 3u, ~i);
        }
    }
}
