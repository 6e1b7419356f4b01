#version 460
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"
#include "mikk_common.glsl"

// Weld 1/2, one invocation per vertex: inserts the vertex into an open-addressing hash table
// keyed by its position, weld normal and UV bits. A slot holds vertex + 1 (0 = empty). The
// first vertex to reach an empty slot claims it; a vertex whose key is already there lowers the
// slot to the smaller index (atomicMin), so after the pass each key's slot holds its lowest
// vertex whatever the scheduling. Slots only ever change between vertices of one key.
// CPU twin: mikktspace::weld.

void main() {
    uint item = gl_GlobalInvocationID.x;
    if (item >= params.count) {
        return;
    }
    uint v = params.base + item;
    uint size = hash_size();
    uint h = key_hash(v) & (size - 1u);
    for (uint probe = 0u; probe < size; probe++) {
        uint slot = HASH() + ((h + probe) & (size - 1u));
        uint occupant = vertex_scratch_compare_swap(slot, 0u, v + 1u);
        if (occupant == 0u) {
            return;
        }
        if (same_key(occupant - 1u, v)) {
            vertex_scratch_min(slot, v + 1u);
            return;
        }
    }
}
