#version 460
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"
#include "mikk_common.glsl"

// Orientation, one invocation per face: an ordinary face keeps its own; a group-with-any face
// takes that of the lowest ordinary face reached by walking around each of its corners through
// group-with-any faces (orientation preserving when there is none). Counts mirrored faces.
// CPU twin: mikktspace::face_orientation.
void main() {
    uint item = gl_GlobalInvocationID.x;
    if (item >= params.count) {
        return;
    }
    uint f = params.base + item;
    uint flags = face_flags(f);
    bool preserving = (flags & PRESERVING) != 0u;
    if ((flags & GROUP_WITH_ANY) != 0u && (flags & DEGENERATE) == 0u) {
        uint best = NO_NEIGHBOR;
        for (uint k = 0u; k < 3u; k++) {
            uint w = welded_corner(3u * f + k);
            uint limit = welded_offset(w + 1u) - welded_offset(w);
            for (uint direction = 0u; direction < 2u; direction++) {
                uint current = f;
                uint corner = k;
                for (uint step = 0u; step < limit; step++) {
                    uint edge = direction == 0u ? corner : (corner + 2u) % 3u;
                    uint next = neighbor(current, edge);
                    if (next == NO_NEIGHBOR || next == f) {
                        break;
                    }
                    if ((face_flags(next) & GROUP_WITH_ANY) == 0u) {
                        best = min(best, next);
                        break;
                    }
                    corner = corner_at(next, w);
                    current = next;
                }
            }
        }
        preserving = best == NO_NEIGHBOR || (face_flags(best) & PRESERVING) != 0u;
    }
    face_scratch_write(ORIENT() + f, preserving ? 1u : 0u);
    if ((flags & DEGENERATE) == 0u && !preserving) {
        info_out_add(params.info_offset + INFO_MIRRORED, 1u);
    }
}
