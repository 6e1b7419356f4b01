#version 460
#extension GL_GOOGLE_include_directive : require
#include "math.glsl"

// The engine's final vertex buffer, on the GPU (optional, after the last pass of either
// algorithm): one invocation per possible output vertex. Output vertex i copies input vertex
// source(i) (itself for i < V, info[INFO_WORDS + i - V] for the split copies); vertices past
// V + splits do nothing. Mode 0 copies `words` words of one engine stream; mode 1 writes the
// tangents and the VkDrawIndexedIndirectCommand; mode 2 the normals tbn replaced (zero or
// non-finite ones in the input), over what mode 0 copied. Rust twin: `gpu::final_vertices`. Its own descriptor set, each
// binding one window (no window arithmetic): the engine's buffers here must fit
// maxStorageBufferRange.

layout(local_size_x = 64) in;

layout(push_constant) uniform FinalParams {
    uint base;              // first item of this dispatch
    uint count;             // items in this dispatch
    uint vertices;          // V
    uint faces;             // F
    uint mode;              // 0: copy a stream, 1: tangents and draw, 2: replaced normals
    uint words;             // mode 0: words per vertex to copy
    uint source_offset;     // words, binding 4
    uint source_stride;
    uint destination_offset;// words, binding 5
    uint destination_stride;
    uint draw_offset;       // mode 1: words into binding 6, or ~0u for none
    uint info_offset;       // words, binding 0
    uint tangents_offset;   // words, binding 1
    uint input_normal_offset; // words, binding 3
    uint input_normal_stride;
} params;

layout(std430, set = 0, binding = 0) readonly buffer F0 { uint v[]; } info_in;
layout(std430, set = 0, binding = 1) readonly buffer F1 { uint v[]; } tangents_in;
layout(std430, set = 0, binding = 2) readonly buffer F2 { uint v[]; } vertex_scratch;
layout(std430, set = 0, binding = 3) readonly buffer F3 { uint v[]; } normals_in;
layout(std430, set = 0, binding = 4) readonly buffer F4 { uint v[]; } source_in;
layout(std430, set = 0, binding = 5) writeonly buffer F5 { uint v[]; } destination_out;
layout(std430, set = 0, binding = 6) writeonly buffer F6 { uint v[]; } draw_out;

#define INFO_WORDS 12u
#define NONE 0xffffffffu

void main() {
    uint item = gl_GlobalInvocationID.x;
    if (item >= params.count) {
        return;
    }
    uint i = params.base + item;
    uint splits = info_in.v[params.info_offset];
    if (params.mode == 1u && i == 0u && params.draw_offset != NONE) {
        uint d = params.draw_offset;
        draw_out.v[d] = 3u * params.faces; // indexCount
        draw_out.v[d + 1u] = 1u;           // instanceCount
        draw_out.v[d + 2u] = 0u;           // firstIndex
        draw_out.v[d + 3u] = 0u;           // vertexOffset
        draw_out.v[d + 4u] = 0u;           // firstInstance
    }
    if (params.vertices == 0u || i >= params.vertices + splits) {
        return; // the draw alone, or past the output vertices
    }
    uint source = i < params.vertices ? i : info_in.v[params.info_offset + INFO_WORDS + i - params.vertices];
    // The passes never name a source past the input; the clamp keeps a corrupted info buffer in
    // bounds too.
    source = min(source, params.vertices - 1u);
    if (params.mode == 0u) {
        uint from = params.source_offset + source * params.source_stride;
        uint to = params.destination_offset + i * params.destination_stride;
        for (uint k = 0u; k < params.words; k++) {
            destination_out.v[to + k] = source_in.v[from + k];
        }
        return;
    }
    uint to = params.destination_offset + i * params.destination_stride;
    if (params.mode == 1u) {
        for (uint k = 0u; k < 4u; k++) {
            destination_out.v[to + k] = tangents_in.v[params.tangents_offset + 4u * i + k];
        }
        return;
    }
    uint w = params.input_normal_offset + source * params.input_normal_stride;
    vec3 n = vec3(uintBitsToFloat(normals_in.v[w]), uintBitsToFloat(normals_in.v[w + 1u]),
                  uintBitsToFloat(normals_in.v[w + 2u]));
    vec3 unit;
    if (!normalized(n, unit)) {
        // Replaced by the passes (sort_normals): the unit normal they used, from the vertex
        // scratch's NORMALS region (words 3 source to 3 source + 2).
        for (uint k = 0u; k < 3u; k++) {
            destination_out.v[to + k] = vertex_scratch.v[3u * source + k];
        }
    }
}
