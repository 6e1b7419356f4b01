#version 460
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

// Adjacency 1/5, one invocation per corner: counts the corners of each vertex (integer atomics:
// the counts do not depend on order). Also clears the statistics words.
void main() {
    uint item = gl_GlobalInvocationID.x;
    if (item >= params.count) {
        return;
    }
    uint c = params.base + item;
    if (c == 0u) {
        for (uint k = 0u; k < INFO_REMAP; k++) {
            info_out_write(params.info_offset + k, 0u);
        }
    }
    vertex_scratch_add(OFFSETS() + corner_vertex(c), 1u);
}
