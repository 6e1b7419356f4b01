#version 460
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

// Assembly 1/2, one invocation per vertex: the output tangent of the vertex and, at a mirror
// seam, of its split copy (appended after the V originals in vertex order); the copy's source
// vertex; the split and fallback counts. CPU twin: lengyel::assemble.

vec4 finished(vec4 t) {
    if (abs(t.w) == 2.0) {
        info_out_add(params.info_offset + INFO_FALLBACKS, 1u);
        t.w *= 0.5;
    }
    return t;
}

void main() {
    uint item = gl_GlobalInvocationID.x;
    if (item >= params.count) {
        return;
    }
    uint v = params.base + item;
    vec4 plus = vertex_slot(v, 0u);
    vec4 minus = vertex_slot(v, 1u);
    write_vec(TANGENT_OUT, params.tangent_offset + 4u * v, finished(plus.w != 0.0 ? plus : minus), 4u);
    if (plus.w != 0.0 && minus.w != 0.0) {
        uint k = vertex_scratch_read(PREFIX() + v);
        write_vec(TANGENT_OUT, params.tangent_offset + 4u * (params.vertices + k), finished(minus), 4u);
        info_out_write(params.info_offset + INFO_REMAP + k, v);
    }
    if (v == 0u) {
        info_out_write(params.info_offset + INFO_SPLITS, vertex_scratch_read(PREFIX() + params.vertices));
    }
}
