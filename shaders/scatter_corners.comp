#version 460
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

// Adjacency 4/5, one invocation per corner: files the corner under its vertex. The slot comes
// from an atomic counter, so the order inside a row is arbitrary until sort_normals sorts it.
// With which = 2 it files the corner under its welded vertex (mikktspace).
void main() {
    uint item = gl_GlobalInvocationID.x;
    if (item >= params.count) {
        return;
    }
    uint c = params.base + item;
    uint v = corner_vertex(c);
    if (params.which == 2u) {
        uint w = vertex_scratch_read(WELD() + v);
        uint slot = vertex_scratch_add(WELD_CURSOR() + w, 1u);
        face_scratch_write(WELDED_CORNERS() + vertex_scratch_read(WELD_OFFSETS() + w) + slot, c);
    } else {
        uint slot = vertex_scratch_add(CURSOR() + v, 1u);
        face_scratch_write(CORNERS() + adjacency_offset(v) + slot, c);
    }
}
