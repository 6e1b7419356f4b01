#version 460
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"
#include "mikk_common.glsl"

// Assembly 2/2, one invocation per input vertex: the first group of its corners keeps the
// vertex, each further group takes the next extra vertex after the V originals (vertex order,
// then order of first corner); writes the tangents, the extra vertices' sources and the new
// index of every corner of the vertex. CPU twin: mikktspace::assemble.
void main() {
    uint item = gl_GlobalInvocationID.x;
    if (item >= params.count) {
        return;
    }
    uint v = params.base + item;
    uint start = adjacency_offset(v);
    uint n = adjacency_offset(v + 1u) - start;
    if (v == 0u) {
        info_out_write(params.info_offset + INFO_SPLITS, vertex_scratch_read(PREFIX() + params.vertices));
    }
    if (n == 0u) {
        write_vec(TANGENT_OUT, params.tangent_offset + 4u * v, vec4(fallback_tangent(unit_normal(v)), 1.0), 4u);
        return;
    }
    uint extra = vertex_scratch_read(PREFIX() + v);
    uint distinct = 0u;
    bool alone = welded_alone(v);
    for (uint j = 0u; j < n; j++) {
        uint c = adjacency_corner(start + j);
        uint group = corner_group(c);
        uint out_vertex = 0xFFFFFFFFu;
        uint earlier = earlier_in_group(v, alone, start, j);
        if (earlier != 0xFFFFFFFFu) {
            out_vertex = index_out_read(params.index_out_offset + earlier);
        } else {
            if (distinct == 0u) {
                out_vertex = v;
            } else {
                uint k = extra + distinct - 1u;
                out_vertex = params.vertices + k;
                info_out_write(params.info_offset + INFO_REMAP + k, v);
            }
            distinct += 1u;
            float w = (group & W_NEGATIVE) != 0u ? -1.0 : 1.0;
            write_vec(TANGENT_OUT, params.tangent_offset + 4u * out_vertex, vec4(corner_frame(c).xyz, w), 4u);
        }
        index_out_write(params.index_out_offset + c, out_vertex);
    }
}
