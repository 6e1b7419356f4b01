#version 460
#extension GL_GOOGLE_include_directive : require
#include "generated/constants.glsl"
#include "math.glsl"

// The engine's final vertex buffer, on the GPU (optional, after the last pass of either
// algorithm): one invocation per possible output vertex. Output vertex i copies input vertex
// source(i) (itself for i < V, info[INFO_WORDS + i - V] for the split copies); vertices past
// V + splits do nothing. FINAL_COPY copies `words` words of one engine stream; FINAL_TANGENTS
// writes the tangents and the VkDrawIndexedIndirectCommand; FINAL_NORMALS the normals tbn
// replaced (zero or non-finite ones in the input), over what FINAL_COPY wrote. Rust twin: `gpu::final_vertices`. Its
// own descriptor set; each binding is three windows of `window` words (the descriptors past a
// binding's reach repeat its last window), as the other passes bind theirs, so the engine's
// buffers may be larger than maxStorageBufferRange.

layout(local_size_x = 64) in;

layout(push_constant) uniform FinalParams {
    uint base;              // first item of this dispatch
    uint count;             // items in this dispatch
    uint vertices;          // V
    uint faces;             // F
    uint mode;              // FINAL_COPY, FINAL_TANGENTS or FINAL_NORMALS
    uint words;             // FINAL_COPY: words per vertex to copy
    uint source_offset;     // words, binding 4
    uint source_stride;
    uint destination_offset;// words, binding 5
    uint destination_stride;
    uint draw_offset;       // mode 1: words into binding 6, or ~0u for none
    uint info_offset;       // words, binding 0
    uint tangents_offset;   // words, binding 1
    uint input_normal_offset; // words, binding 3
    uint input_normal_stride;
    uint tangent_format;    // FINAL_TANGENTS: a TANGENT_FORMAT_* code
    uint window;            // words per descriptor window
} params;

layout(std430, set = 0, binding = 0) readonly buffer F0 { uint v[]; } info_in[3];
layout(std430, set = 0, binding = 1) readonly buffer F1 { uint v[]; } tangents_in[3];
layout(std430, set = 0, binding = 2) readonly buffer F2 { uint v[]; } vertex_scratch[3];
layout(std430, set = 0, binding = 3) readonly buffer F3 { uint v[]; } normals_in[3];
layout(std430, set = 0, binding = 4) readonly buffer F4 { uint v[]; } source_in[3];
layout(std430, set = 0, binding = 5) writeonly buffer F5 { uint v[]; } destination_out[3];
layout(std430, set = 0, binding = 6) writeonly buffer F6 { uint v[]; } draw_out[3];

// Word w of a binding: in the window that holds it.
#define WINDOW_READ(BUFFER) \
    if (w < params.window) { return BUFFER[0].v[w]; } \
    if (w < 2u * params.window) { return BUFFER[1].v[w - params.window]; } \
    return BUFFER[2].v[w - 2u * params.window];
#define WINDOW_WRITE(BUFFER) \
    if (w < params.window) { BUFFER[0].v[w] = value; return; } \
    if (w < 2u * params.window) { BUFFER[1].v[w - params.window] = value; return; } \
    BUFFER[2].v[w - 2u * params.window] = value;

uint info(uint w) { WINDOW_READ(info_in) }
uint tangent_word(uint w) { WINDOW_READ(tangents_in) }
uint scratch_word(uint w) { WINDOW_READ(vertex_scratch) }
uint input_normal_word(uint w) { WINDOW_READ(normals_in) }
uint source_word(uint w) { WINDOW_READ(source_in) }
void destination(uint w, uint value) { WINDOW_WRITE(destination_out) }
void draw(uint w, uint value) { WINDOW_WRITE(draw_out) }

#define NONE 0xffffffffu

// The stored tangent formats, operation for operation as src/packing.rs (its module docs are
// the specification).
int snorm16(float x) { return int(roundEven(clamp(x, -1.0, 1.0) * 32767.0)); }
int snorm8(float x) { return int(roundEven(clamp(x, -1.0, 1.0) * 127.0)); }
uint halves(int low, int high) { return (uint(low) & 0xffffu) | (uint(high) << 16); }
float sign_not_zero(float x) { return x >= 0.0 ? 1.0 : -1.0; }

vec2 octahedral(vec3 v) {
    precise float l1 = abs(v.x) + abs(v.y) + abs(v.z);
    precise float x = divide(v.x, l1);
    precise float y = divide(v.y, l1);
    if (v.z < 0.0) {
        precise float fx = (1.0 - abs(y)) * sign_not_zero(x);
        precise float fy = (1.0 - abs(x)) * sign_not_zero(y);
        return vec2(fx, fy);
    }
    return vec2(x, y);
}

vec4 qtangent(vec4 tangent, vec3 n) {
    vec3 t = tangent.xyz;
    vec3 b = cross3(n, t);
    // m[row][column] of the columns t, b, n.
    float m00 = t.x, m01 = b.x, m02 = n.x;
    float m10 = t.y, m11 = b.y, m12 = n.y;
    float m20 = t.z, m21 = b.z, m22 = n.z;
    precise float trace = m00 + m11 + m22;
    precise vec4 q;
    if (trace > 0.0) {
        precise float radicand = trace + 1.0;
        precise float s = square_root(radicand) * 2.0;
        q = vec4(divide(m21 - m12, s), divide(m02 - m20, s), divide(m10 - m01, s), 0.25 * s);
    } else if (m00 > m11 && m00 > m22) {
        precise float radicand = 1.0 + m00 - m11 - m22;
        precise float s = square_root(radicand) * 2.0;
        q = vec4(0.25 * s, divide(m01 + m10, s), divide(m02 + m20, s), divide(m21 - m12, s));
    } else if (m11 > m22) {
        precise float radicand = 1.0 + m11 - m00 - m22;
        precise float s = square_root(radicand) * 2.0;
        q = vec4(divide(m01 + m10, s), 0.25 * s, divide(m12 + m21, s), divide(m02 - m20, s));
    } else {
        precise float radicand = 1.0 + m22 - m00 - m11;
        precise float s = square_root(radicand) * 2.0;
        q = vec4(divide(m02 + m20, s), divide(m12 + m21, s), 0.25 * s, divide(m10 - m01, s));
    }
    precise float length_squared = q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w;
    precise float length = square_root(length_squared);
    precise vec4 unit = divide4(q, length);
    if (unit.w < 0.0) {
        unit = -unit;
    }
    unit.w = max(unit.w, uintBitsToFloat(0x38000100u)); // 1 / 32767 in f32, as packing.rs has it
    if (tangent.w < 0.0) {
        unit = -unit;
    }
    return unit;
}

// The words of `tangent` (at unit normal `n`) in `format`; `count` of them are used.
uvec4 encode_tangent(uint format, vec4 tangent, vec3 n, out uint count) {
    if (format == TANGENT_FORMAT_SNORM16) {
        count = 2u;
        return uvec4(halves(snorm16(tangent.x), snorm16(tangent.y)),
                     halves(snorm16(tangent.z), snorm16(tangent.w)), 0u, 0u);
    }
    if (format == TANGENT_FORMAT_SNORM8) {
        count = 1u;
        uint word = (uint(snorm8(tangent.x)) & 0xffu) | ((uint(snorm8(tangent.y)) & 0xffu) << 8)
            | ((uint(snorm8(tangent.z)) & 0xffu) << 16) | (uint(snorm8(tangent.w)) << 24);
        return uvec4(word, 0u, 0u, 0u);
    }
    if (format == TANGENT_FORMAT_OCTAHEDRAL16) {
        count = 1u;
        vec2 p = octahedral(tangent.xyz);
        int sign_bit = tangent.w < 0.0 ? 1 : 0;
        return uvec4(halves(snorm16(p.x), (snorm16(p.y) & ~1) | sign_bit), 0u, 0u, 0u);
    }
    if (format == TANGENT_FORMAT_QTANGENT16) {
        count = 2u;
        vec4 q = qtangent(tangent, n);
        return uvec4(halves(snorm16(q.x), snorm16(q.y)), halves(snorm16(q.z), snorm16(q.w)), 0u, 0u);
    }
    count = 4u;
    return floatBitsToUint(tangent);
}

void main() {
    uint item = gl_GlobalInvocationID.x;
    if (item >= params.count) {
        return;
    }
    uint i = params.base + item;
    uint splits = info(params.info_offset);
    if (params.mode == FINAL_TANGENTS && i == 0u && params.draw_offset != NONE) {
        uint d = params.draw_offset;
        draw(d, 3u * params.faces); // indexCount
        draw(d + 1u, 1u);           // instanceCount
        draw(d + 2u, 0u);           // firstIndex
        draw(d + 3u, 0u);           // vertexOffset
        draw(d + 4u, 0u);           // firstInstance
    }
    if (params.vertices == 0u || i >= params.vertices + splits) {
        return; // the draw alone, or past the output vertices
    }
    uint source = i < params.vertices ? i : info(params.info_offset + INFO_WORDS + i - params.vertices);
    // The passes never name a source past the input; the clamp keeps a corrupted info buffer in
    // bounds too.
    source = min(source, params.vertices - 1u);
    if (params.mode == FINAL_COPY) {
        uint from = params.source_offset + source * params.source_stride;
        uint to = params.destination_offset + i * params.destination_stride;
        for (uint k = 0u; k < params.words; k++) {
            destination(to + k, source_word(from + k));
        }
        return;
    }
    uint to = params.destination_offset + i * params.destination_stride;
    if (params.mode == FINAL_TANGENTS) {
        uint t = params.tangents_offset + 4u * i;
        vec4 tangent = uintBitsToFloat(uvec4(tangent_word(t), tangent_word(t + 1u),
                                             tangent_word(t + 2u), tangent_word(t + 3u)));
        // The unit normal the passes used for the source vertex (vertex scratch NORMALS).
        vec3 n = uintBitsToFloat(uvec3(scratch_word(3u * source), scratch_word(3u * source + 1u),
                                       scratch_word(3u * source + 2u)));
        uint count;
        uvec4 words = encode_tangent(params.tangent_format, tangent, n, count);
        for (uint k = 0u; k < count; k++) {
            destination(to + k, words[k]);
        }
        return;
    }
    uint w = params.input_normal_offset + source * params.input_normal_stride;
    vec3 n = vec3(uintBitsToFloat(input_normal_word(w)), uintBitsToFloat(input_normal_word(w + 1u)),
                  uintBitsToFloat(input_normal_word(w + 2u)));
    vec3 unit;
    if (!normalized(n, unit)) {
        // Replaced by the passes (sort_normals): the unit normal they used, from the vertex
        // scratch's NORMALS region (words 3 source to 3 source + 2).
        for (uint k = 0u; k < 3u; k++) {
            destination(to + k, scratch_word(3u * source + k));
        }
    }
}
