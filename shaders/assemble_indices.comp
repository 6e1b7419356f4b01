#version 460
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

// Assembly 2/2, one invocation per corner: the new index buffer (a mirrored face's corner at a
// split vertex points at the copy). CPU twin: lengyel::assemble.
void main() {
    uint item = gl_GlobalInvocationID.x;
    if (item >= params.count) {
        return;
    }
    uint c = params.base + item;
    uint v = corner_vertex(c);
    uint k = vertex_scratch_read(PREFIX() + v);
    bool split = vertex_scratch_read(PREFIX() + v + 1u) != k;
    bool mirrored = face_orientation(c / 3u) < 0.0;
    index_out_write(params.index_out_offset + c, (mirrored && split) ? params.vertices + k : v);
}
