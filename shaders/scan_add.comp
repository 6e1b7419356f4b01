#version 460
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

// Scan 3/3, one invocation per chunk: adds the chunk's offset to its words.
void main() {
    uint item = gl_GlobalInvocationID.x;
    if (item >= params.count) {
        return;
    }
    uint chunk = params.base + item;
    uint base = params.which == 0u ? OFFSETS() : params.which == 1u ? PREFIX() : WELD_OFFSETS();
    uint n = params.vertices + 1u;
    uint add = vertex_scratch_read(CHUNKS() + chunk);
    uint end = min(n, chunk * CHUNK + CHUNK);
    for (uint j = chunk * CHUNK; j < end; j++) {
        vertex_scratch_write(base + j, vertex_scratch_read(base + j) + add);
    }
}
