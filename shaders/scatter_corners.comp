#version 460
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

// Adjacency 4/5, one invocation per corner: files the corner under its vertex. The slot comes
// from an atomic counter, so the order inside a row is arbitrary until sort_normals sorts it
// (with reverse_rows, a test hook, the row fills from its end, so that the sort has work to do
// even where the invocations ran in order). With which = 2 it files the corner under its welded
// vertex (mikktspace).
void main() {
    uint item = gl_GlobalInvocationID.x;
    if (item >= params.count) {
        return;
    }
    uint c = params.base + item;
    uint v = corner_vertex(c);
    if (params.which == 2u) {
        uint w = vertex_scratch_read(WELD() + v);
        uint start = vertex_scratch_read(WELD_OFFSETS() + w);
        uint slot = vertex_scratch_add(WELD_CURSOR() + w, 1u);
        if (params.reverse_rows != 0u) {
            slot = vertex_scratch_read(WELD_OFFSETS() + w + 1u) - start - 1u - slot;
        }
        face_scratch_write(WELDED_CORNERS() + start + slot, c);
    } else {
        uint start = adjacency_offset(v);
        uint slot = vertex_scratch_add(CURSOR() + v, 1u);
        if (params.reverse_rows != 0u) {
            slot = adjacency_offset(v + 1u) - start - 1u - slot;
        }
        face_scratch_write(CORNERS() + start + slot, c);
    }
}
