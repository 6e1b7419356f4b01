#version 460
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"
#include "mikk_common.glsl"

// Weld 2/2, one invocation per vertex: finds the vertex's key in the hash table and records
// the lowest vertex with that key as its welded vertex. CPU twin: mikktspace::weld.

void main() {
    uint item = gl_GlobalInvocationID.x;
    if (item >= params.count) {
        return;
    }
    uint v = params.base + item;
    uint size = hash_size();
    uint h = key_hash(v) & (size - 1u);
    uint result = v;
    for (uint probe = 0u; probe < size; probe++) {
        uint occupant = vertex_scratch_read(HASH() + ((h + probe) & (size - 1u)));
        if (occupant != 0u && same_key(occupant - 1u, v)) {
            result = occupant - 1u;
            break;
        }
    }
    vertex_scratch_write(WELD() + v, result);
}
