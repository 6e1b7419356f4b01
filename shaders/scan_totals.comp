#version 460
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

// Scan 2/3, a single invocation: exclusive prefix sum of the chunk totals.
void main() {
    if (gl_GlobalInvocationID.x != 0u || params.base != 0u) {
        return;
    }
    uint chunks = (params.vertices + 1u + CHUNK - 1u) / CHUNK;
    uint running = 0u;
    for (uint k = 0u; k < chunks; k++) {
        uint x = vertex_scratch_read(CHUNKS() + k);
        vertex_scratch_write(CHUNKS() + k, running);
        running += x;
    }
}
