#version 460
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

// Adjacency 1/5, one invocation per corner: counts the corners of each vertex (integer atomics:
// the counts do not depend on order), and reports the first index past the last vertex (the
// input check; scan_totals copies the reports into the info header). Also clears the statistics
// words. With which = 2 it counts the corners of each welded vertex instead (mikktspace).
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
    }
    if (params.which == 0u && stored_index(c) >= params.vertices) {
        // The lowest such corner wins (an atomic maximum of the complement).
        vertex_scratch_max(PROBLEMS(), ~c);
    }
    uint v = corner_vertex(c);
    if (params.which == 2u) {
        vertex_scratch_add(WELD_OFFSETS() + vertex_scratch_read(WELD() + v), 1u);
    } else {
        vertex_scratch_add(OFFSETS() + v, 1u);
    }
}
