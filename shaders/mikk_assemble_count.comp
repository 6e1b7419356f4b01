#version 460
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"
#include "mikk_common.glsl"

// Assembly 1/2, one invocation per input vertex: how many distinct groups its corners belong
// to; every group after the first becomes an extra output vertex (counted for the scan).
// CPU twin: mikktspace::assemble.

void main() {
    uint item = gl_GlobalInvocationID.x;
    if (item >= params.count) {
        return;
    }
    uint v = params.base + item;
    uint start = adjacency_offset(v);
    uint n = adjacency_offset(v + 1u) - start;
    uint distinct = 0u;
    uint fallbacks = n == 0u ? 1u : 0u;
    bool alone = welded_alone(v);
    for (uint j = 0u; j < n; j++) {
        if (earlier_in_group(v, alone, start, j) == 0xFFFFFFFFu) {
            distinct += 1u;
            if ((corner_group(adjacency_corner(start + j)) & FALLBACK) != 0u) {
                fallbacks += 1u;
            }
        }
    }
    vertex_scratch_write(PREFIX() + v, distinct > 1u ? distinct - 1u : 0u);
    if (fallbacks > 0u) {
        info_out_add(params.info_offset + INFO_FALLBACKS, fallbacks);
    }
}
