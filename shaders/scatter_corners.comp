#version 460
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

// Adjacency 4/5, one invocation per corner: files the corner under its vertex. The slot comes
// from an atomic counter, so the order inside a row is arbitrary until sort_normals sorts it.
void main() {
    uint item = gl_GlobalInvocationID.x;
    if (item >= params.count) {
        return;
    }
    uint c = params.base + item;
    uint v = corner_vertex(c);
    uint slot = vertex_scratch_add(CURSOR() + v, 1u);
    face_scratch_write(CORNERS() + adjacency_offset(v) + slot, c);
}
