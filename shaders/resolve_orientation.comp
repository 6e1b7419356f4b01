#version 460
// Pass 1b, one invocation per face: a degenerate face takes the orientation of the first
// non-degenerate face around its corners, doubled to mark it (+2 when there is none).
// CPU twin: lengyel::resolve_orientation.
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

float resolve(uint face) {
    float own = face_record(face).w;
    if (own != 0.0) {
        return own;
    }
    for (uint k = 0u; k < 3u; k++) {
        uint v = face_index(face, k);
        uint end = adjacency_offset(v + 1u);
        for (uint c = adjacency_offset(v); c < end; c++) {
            float neighbour = face_record(adjacency_corner(c) / 3u).w;
            if (neighbour != 0.0) {
                return 2.0 * neighbour;
            }
        }
    }
    return 2.0;
}

void main() {
    uint item = gl_GlobalInvocationID.x;
    if (item >= params.count) {
        return;
    }
    uint face = params.base + item;
    write_orientation(face, resolve(face));
}
