#version 460
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"
#include "mikk_common.glsl"

// Neighbours, one invocation per face: across each edge a -> b, the lowest face with the edge
// b -> a, provided this face is the lowest with a -> b (a symmetric relation; MikkTSpace's
// pairing on manifold edges). Scans the shorter welded row of a and b.
// CPU twin: mikktspace::face_neighbors.
void main() {
    uint item = gl_GlobalInvocationID.x;
    if (item >= params.count) {
        return;
    }
    uint f = params.base + item;
    bool degenerate = (face_flags(f) & DEGENERATE) != 0u;
    for (uint k = 0u; k < 3u; k++) {
        uint result = NO_NEIGHBOR;
        if (!degenerate) {
            uint a = welded_corner(3u * f + k);
            uint b = welded_corner(3u * f + (k + 1u) % 3u);
            uint start_a = welded_offset(a);
            uint count_a = welded_offset(a + 1u) - start_a;
            uint start_b = welded_offset(b);
            uint count_b = welded_offset(b + 1u) - start_b;
            // Scan the shorter row; each of its corners sits at `at` (a or b), so only the
            // face's two edges through that corner can be a -> b or b -> a.
            bool at_a = !(count_b < count_a);
            uint start = at_a ? start_a : start_b;
            uint count = at_a ? count_a : count_b;
            uint other = at_a ? b : a;
            uint lowest_ab = NO_NEIGHBOR;
            uint lowest_ba = NO_NEIGHBOR;
            for (uint i = 0u; i < count; i++) {
                uint c = welded_adjacent(start + i);
                uint g = c / 3u;
                if ((face_flags(g) & DEGENERATE) != 0u) {
                    continue;
                }
                uint j = c % 3u;
                bool forward = welded_corner(3u * g + (j + 1u) % 3u) == other;
                bool backward = welded_corner(3u * g + (j + 2u) % 3u) == other;
                bool ab = at_a ? forward : backward;
                bool ba = at_a ? backward : forward;
                if (ab) {
                    lowest_ab = min(lowest_ab, g);
                }
                if (ba) {
                    lowest_ba = min(lowest_ba, g);
                }
            }
            if (lowest_ab == f) {
                result = lowest_ba;
            }
        }
        face_scratch_write(NEIGHBORS() + 3u * f + k, result);
    }
}
