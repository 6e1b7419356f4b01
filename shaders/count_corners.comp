#version 460
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

// The first non-finite coordinate of a vector (check_inputs found one), as the CPU reports it.
uint first_non_finite(vec3 v) {
    for (uint k = 0u; k < 2u; k++) {
        if (isnan(v[k]) || isinf(v[k])) {
            return floatBitsToUint(v[k]);
        }
    }
    return floatBitsToUint(v[2]);
}

// Adjacency 1/5, one invocation per corner: counts the corners of each vertex (integer atomics:
// the counts do not depend on order). Also clears the statistics words and writes
// check_inputs' reports into the info header. With which = 2 it counts the corners of each
// welded vertex instead (mikktspace).
void main() {
    uint item = gl_GlobalInvocationID.x;
    if (item >= params.count) {
        return;
    }
    uint c = params.base + item;
    if (c == 0u && params.which == 0u) {
        for (uint k = 0u; k < INFO_PROBLEMS; k++) {
            info_out_write(params.info_offset + k, 0u);
        }
        for (uint k = 0u; k < 4u; k++) {
            uint report = vertex_scratch_read(PROBLEMS() + k);
            uint at = ~report;
            uint value = 0u;
            if (report != 0u) {
                switch (k) {
                case 0u: value = stored_index(at); break;
                case 1u: value = first_non_finite(stored_position(at)); break;
                case 2u: value = first_non_finite(vec3(stored_uv(at), 0.0)); break;
                case 3u: value = first_non_finite(stored_normal(at)); break;
                }
            }
            info_out_write(params.info_offset + INFO_PROBLEMS + 2u * k, report == 0u ? 0u : at + 1u);
            info_out_write(params.info_offset + INFO_PROBLEMS + 2u * k + 1u, value);
        }
    }
    uint v = corner_vertex(c);
    if (params.which == 2u) {
        vertex_scratch_add(WELD_OFFSETS() + vertex_scratch_read(WELD() + v), 1u);
    } else {
        vertex_scratch_add(OFFSETS() + v, 1u);
    }
}
