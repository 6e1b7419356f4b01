#version 460
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

// Scan 1/3, one invocation per chunk of CHUNK words: exclusive prefix sum inside the chunk,
// chunk total to CHUNKS. Scans the adjacency counts (which = 0), the split flags (which = 1) or
// the welded adjacency counts (which = 2), V + 1 words each. CPU twins: the counting sort of mesh::Adjacency::build, lengyel::assemble.
void main() {
    uint item = gl_GlobalInvocationID.x;
    if (item >= params.count) {
        return;
    }
    uint chunk = params.base + item;
    uint base = params.which == 0u ? OFFSETS() : params.which == 1u ? PREFIX() : WELD_OFFSETS();
    uint n = params.vertices + 1u;
    uint start = chunk * CHUNK;
    uint end = min(n, start + CHUNK);
    uint running = 0u;
    for (uint j = start; j < end; j++) {
        uint x = vertex_scratch_read(base + j);
        vertex_scratch_write(base + j, running);
        running += x;
    }
    vertex_scratch_write(CHUNKS() + chunk, running);
}
