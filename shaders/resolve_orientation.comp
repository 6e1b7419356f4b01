#version 460
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

// Pass 1b, one invocation per face: a degenerate face takes the orientation of the first
// non-degenerate face around its corners, doubled to mark it (+2 when there is none); counts
// degenerate and mirrored faces. CPU twin: lengyel::resolve_orientation.
float resolve(uint face) {
    float own = face_record(face).w;
    if (own != 0.0) {
        return own;
    }
    for (uint k = 0u; k < 3u; k++) {
        uint v = corner_vertex(3u * face + k);
        uint end = adjacency_offset(v + 1u);
        for (uint i = adjacency_offset(v); i < end; i++) {
            float neighbour = face_record(adjacency_corner(i) / 3u).w;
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
    float orientation = resolve(face);
    face_scratch_write(ORIENTATIONS() + face, floatBitsToUint(orientation));
    if (abs(orientation) == 2.0) {
        info_out_add(params.info_offset + INFO_DEGENERATE, 1u);
    }
    if (orientation < 0.0) {
        info_out_add(params.info_offset + INFO_MIRRORED, 1u);
    }
}
