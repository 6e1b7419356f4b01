#version 460
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

// The first non-finite coordinate of a vector (the input check found one), as the CPU reports it.
uint first_non_finite(vec3 v) {
    for (uint k = 0u; k < 2u; k++) {
        if (isnan(v[k]) || isinf(v[k])) {
            return floatBitsToUint(v[k]);
        }
    }
    return floatBitsToUint(v[2]);
}

// The input check's four reports (count_corners: indices; sort_normals: positions, uvs,
// normals), complements of the first offender in the vertex scratch, into the info header:
// 1 + the offender (0: none) and its value.
void copy_problem_reports() {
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

// Scan 2/3, a single invocation: exclusive prefix sum of the chunk totals. A scan after the
// first adjacency (which != 0: both algorithms run one after sort_normals) also copies the
// input check's reports, complete by then.
void main() {
    if (gl_GlobalInvocationID.x != 0u || params.base != 0u) {
        return;
    }
    if (params.which != 0u) {
        copy_problem_reports();
    }
    uint chunks = (params.vertices + 1u + CHUNK - 1u) / CHUNK;
    uint running = 0u;
    for (uint k = 0u; k < chunks; k++) {
        uint x = vertex_scratch_read(CHUNKS() + k);
        vertex_scratch_write(CHUNKS() + k, running);
        running += x;
    }
}
