// Shared by every pass of both algorithms: bindings, push constants, word accessors, the
// checked input readers and float helpers. Rust twins: `gpu::core::Binding` and
// `gpu::core::Params`; the float helpers mirror `math::dot` and `math::cross` operation for
// operation.
//
// Every binding is a buffer of 32-bit words seen through PARTS windows of at most
// maxStorageBufferRange bytes (9 bindings x 3 windows = 27 storage buffers, within lavapipe's
// limit of 32 per stage). Word w of binding b lives in window w / window[b] (found by comparing). The caller's vertex
// streams are read word by word at (offset + vertex * stride), so interleaved layouts work.
// Windows are chosen by a switch over constant indices: no descriptor-indexing feature needed.

#define PARTS 3
// Windows of each binding (1, 2 or PARTS) this pipeline was built for: specialization constants,
// so a binding of one window (the usual case) is read with no window arithmetic at all and the
// windows a binding does not use are compiled out. On lavapipe every buffer access is a loop over
// the lanes, so each access the compiler cannot remove costs; so would a division (scalar on x86).
layout(constant_id = 0) const uint WINDOWS_0 = PARTS;
layout(constant_id = 1) const uint WINDOWS_1 = PARTS;
layout(constant_id = 2) const uint WINDOWS_2 = PARTS;
layout(constant_id = 3) const uint WINDOWS_3 = PARTS;
layout(constant_id = 4) const uint WINDOWS_4 = PARTS;
layout(constant_id = 5) const uint WINDOWS_5 = PARTS;
layout(constant_id = 6) const uint WINDOWS_6 = PARTS;
layout(constant_id = 7) const uint WINDOWS_7 = PARTS;
layout(constant_id = 8) const uint WINDOWS_8 = PARTS;
#define CHUNK 256u

#include "math.glsl"

layout(local_size_x = 64) in;

layout(push_constant) uniform Params {
    uint base;            // first item of this dispatch
    uint count;           // items in this dispatch
    uint vertices;        // V
    uint faces;           // F
    uint window[9];       // words per window, per binding
    uint index_offset;    // words, binding 0
    uint position_offset; // words, binding 1
    uint position_stride;
    uint uv_offset;       // words, binding 2
    uint uv_stride;
    uint normal_offset;   // words, binding 3
    uint normal_stride;
    uint tangent_offset;  // words, binding 6
    uint index_out_offset;// words, binding 7
    uint info_offset;     // words, binding 8
    uint which;           // 0 = adjacency of the input vertices, 1 = split prefix,
                          // 2 = adjacency of the welded vertices (mikktspace)
    uint reverse_rows;    // test hook: scatter_corners files each row back to front
} params;

// The input's form, a specialisation constant so the usual form (u32 indices, v-up uvs) is
// compiled with neither branch: FLAG_* bits.
layout(constant_id = 9) const uint INPUT_FLAGS = 0u;
#define FLAG_UV_V_DOWN 1u    // uvs as glTF stores them: tbn reads 1 - v
#define FLAG_INDICES_U16 2u  // two 16-bit indices per word, the first in the low half

layout(std430, set = 0, binding = 0) restrict buffer B0 { uint v[]; } index_in[PARTS];
layout(std430, set = 0, binding = 1) restrict buffer B1 { uint v[]; } position_in[PARTS];
layout(std430, set = 0, binding = 2) restrict buffer B2 { uint v[]; } uv_in[PARTS];
layout(std430, set = 0, binding = 3) restrict buffer B3 { uint v[]; } normal_in[PARTS];
layout(std430, set = 0, binding = 4) restrict buffer B4 { uint v[]; } vertex_scratch[PARTS];
layout(std430, set = 0, binding = 5) restrict buffer B5 { uint v[]; } face_scratch[PARTS];
layout(std430, set = 0, binding = 6) restrict buffer B6 { uint v[]; } tangent_out[PARTS];
layout(std430, set = 0, binding = 7) restrict buffer B7 { uint v[]; } index_out[PARTS];
layout(std430, set = 0, binding = 8) restrict buffer B8 { uint v[]; } info_out[PARTS];

uint index_in_read(uint w) {
    if (WINDOWS_0 == 1u) { return index_in[0].v[w]; }
    uint window = params.window[0];
    if (w < window) { return index_in[0].v[w]; }
    if (WINDOWS_0 == 2u || w < 2u * window) { return index_in[1].v[w - window]; }
    return index_in[2].v[w - 2u * window];
}
void index_in_write(uint w, uint value) {
    if (WINDOWS_0 == 1u) { index_in[0].v[w] = value; return; }
    uint window = params.window[0];
    if (w < window) { index_in[0].v[w] = value; return; }
    if (WINDOWS_0 == 2u || w < 2u * window) { index_in[1].v[w - window] = value; return; }
    index_in[2].v[w - 2u * window] = value;
}
uint index_in_add(uint w, uint value) {
    if (WINDOWS_0 == 1u) { return atomicAdd(index_in[0].v[w], value); }
    uint window = params.window[0];
    if (w < window) { return atomicAdd(index_in[0].v[w], value); }
    if (WINDOWS_0 == 2u || w < 2u * window) { return atomicAdd(index_in[1].v[w - window], value); }
    return atomicAdd(index_in[2].v[w - 2u * window], value);
}

uint position_in_read(uint w) {
    if (WINDOWS_1 == 1u) { return position_in[0].v[w]; }
    uint window = params.window[1];
    if (w < window) { return position_in[0].v[w]; }
    if (WINDOWS_1 == 2u || w < 2u * window) { return position_in[1].v[w - window]; }
    return position_in[2].v[w - 2u * window];
}
void position_in_write(uint w, uint value) {
    if (WINDOWS_1 == 1u) { position_in[0].v[w] = value; return; }
    uint window = params.window[1];
    if (w < window) { position_in[0].v[w] = value; return; }
    if (WINDOWS_1 == 2u || w < 2u * window) { position_in[1].v[w - window] = value; return; }
    position_in[2].v[w - 2u * window] = value;
}
uint position_in_add(uint w, uint value) {
    if (WINDOWS_1 == 1u) { return atomicAdd(position_in[0].v[w], value); }
    uint window = params.window[1];
    if (w < window) { return atomicAdd(position_in[0].v[w], value); }
    if (WINDOWS_1 == 2u || w < 2u * window) { return atomicAdd(position_in[1].v[w - window], value); }
    return atomicAdd(position_in[2].v[w - 2u * window], value);
}

uint uv_in_read(uint w) {
    if (WINDOWS_2 == 1u) { return uv_in[0].v[w]; }
    uint window = params.window[2];
    if (w < window) { return uv_in[0].v[w]; }
    if (WINDOWS_2 == 2u || w < 2u * window) { return uv_in[1].v[w - window]; }
    return uv_in[2].v[w - 2u * window];
}
void uv_in_write(uint w, uint value) {
    if (WINDOWS_2 == 1u) { uv_in[0].v[w] = value; return; }
    uint window = params.window[2];
    if (w < window) { uv_in[0].v[w] = value; return; }
    if (WINDOWS_2 == 2u || w < 2u * window) { uv_in[1].v[w - window] = value; return; }
    uv_in[2].v[w - 2u * window] = value;
}
uint uv_in_add(uint w, uint value) {
    if (WINDOWS_2 == 1u) { return atomicAdd(uv_in[0].v[w], value); }
    uint window = params.window[2];
    if (w < window) { return atomicAdd(uv_in[0].v[w], value); }
    if (WINDOWS_2 == 2u || w < 2u * window) { return atomicAdd(uv_in[1].v[w - window], value); }
    return atomicAdd(uv_in[2].v[w - 2u * window], value);
}

uint normal_in_read(uint w) {
    if (WINDOWS_3 == 1u) { return normal_in[0].v[w]; }
    uint window = params.window[3];
    if (w < window) { return normal_in[0].v[w]; }
    if (WINDOWS_3 == 2u || w < 2u * window) { return normal_in[1].v[w - window]; }
    return normal_in[2].v[w - 2u * window];
}
void normal_in_write(uint w, uint value) {
    if (WINDOWS_3 == 1u) { normal_in[0].v[w] = value; return; }
    uint window = params.window[3];
    if (w < window) { normal_in[0].v[w] = value; return; }
    if (WINDOWS_3 == 2u || w < 2u * window) { normal_in[1].v[w - window] = value; return; }
    normal_in[2].v[w - 2u * window] = value;
}
uint normal_in_add(uint w, uint value) {
    if (WINDOWS_3 == 1u) { return atomicAdd(normal_in[0].v[w], value); }
    uint window = params.window[3];
    if (w < window) { return atomicAdd(normal_in[0].v[w], value); }
    if (WINDOWS_3 == 2u || w < 2u * window) { return atomicAdd(normal_in[1].v[w - window], value); }
    return atomicAdd(normal_in[2].v[w - 2u * window], value);
}

uint vertex_scratch_read(uint w) {
    if (WINDOWS_4 == 1u) { return vertex_scratch[0].v[w]; }
    uint window = params.window[4];
    if (w < window) { return vertex_scratch[0].v[w]; }
    if (WINDOWS_4 == 2u || w < 2u * window) { return vertex_scratch[1].v[w - window]; }
    return vertex_scratch[2].v[w - 2u * window];
}
void vertex_scratch_write(uint w, uint value) {
    if (WINDOWS_4 == 1u) { vertex_scratch[0].v[w] = value; return; }
    uint window = params.window[4];
    if (w < window) { vertex_scratch[0].v[w] = value; return; }
    if (WINDOWS_4 == 2u || w < 2u * window) { vertex_scratch[1].v[w - window] = value; return; }
    vertex_scratch[2].v[w - 2u * window] = value;
}
uint vertex_scratch_compare_swap(uint w, uint expected, uint value) {
    if (WINDOWS_4 == 1u) { return atomicCompSwap(vertex_scratch[0].v[w], expected, value); }
    uint window = params.window[4];
    if (w < window) { return atomicCompSwap(vertex_scratch[0].v[w], expected, value); }
    if (WINDOWS_4 == 2u || w < 2u * window) { return atomicCompSwap(vertex_scratch[1].v[w - window], expected, value); }
    return atomicCompSwap(vertex_scratch[2].v[w - 2u * window], expected, value);
}
uint vertex_scratch_min(uint w, uint value) {
    if (WINDOWS_4 == 1u) { return atomicMin(vertex_scratch[0].v[w], value); }
    uint window = params.window[4];
    if (w < window) { return atomicMin(vertex_scratch[0].v[w], value); }
    if (WINDOWS_4 == 2u || w < 2u * window) { return atomicMin(vertex_scratch[1].v[w - window], value); }
    return atomicMin(vertex_scratch[2].v[w - 2u * window], value);
}
uint vertex_scratch_max(uint w, uint value) {
    if (WINDOWS_4 == 1u) { return atomicMax(vertex_scratch[0].v[w], value); }
    uint window = params.window[4];
    if (w < window) { return atomicMax(vertex_scratch[0].v[w], value); }
    if (WINDOWS_4 == 2u || w < 2u * window) { return atomicMax(vertex_scratch[1].v[w - window], value); }
    return atomicMax(vertex_scratch[2].v[w - 2u * window], value);
}
uint vertex_scratch_add(uint w, uint value) {
    if (WINDOWS_4 == 1u) { return atomicAdd(vertex_scratch[0].v[w], value); }
    uint window = params.window[4];
    if (w < window) { return atomicAdd(vertex_scratch[0].v[w], value); }
    if (WINDOWS_4 == 2u || w < 2u * window) { return atomicAdd(vertex_scratch[1].v[w - window], value); }
    return atomicAdd(vertex_scratch[2].v[w - 2u * window], value);
}

uint face_scratch_read(uint w) {
    if (WINDOWS_5 == 1u) { return face_scratch[0].v[w]; }
    uint window = params.window[5];
    if (w < window) { return face_scratch[0].v[w]; }
    if (WINDOWS_5 == 2u || w < 2u * window) { return face_scratch[1].v[w - window]; }
    return face_scratch[2].v[w - 2u * window];
}
void face_scratch_write(uint w, uint value) {
    if (WINDOWS_5 == 1u) { face_scratch[0].v[w] = value; return; }
    uint window = params.window[5];
    if (w < window) { face_scratch[0].v[w] = value; return; }
    if (WINDOWS_5 == 2u || w < 2u * window) { face_scratch[1].v[w - window] = value; return; }
    face_scratch[2].v[w - 2u * window] = value;
}
uint face_scratch_add(uint w, uint value) {
    if (WINDOWS_5 == 1u) { return atomicAdd(face_scratch[0].v[w], value); }
    uint window = params.window[5];
    if (w < window) { return atomicAdd(face_scratch[0].v[w], value); }
    if (WINDOWS_5 == 2u || w < 2u * window) { return atomicAdd(face_scratch[1].v[w - window], value); }
    return atomicAdd(face_scratch[2].v[w - 2u * window], value);
}

uint tangent_out_read(uint w) {
    if (WINDOWS_6 == 1u) { return tangent_out[0].v[w]; }
    uint window = params.window[6];
    if (w < window) { return tangent_out[0].v[w]; }
    if (WINDOWS_6 == 2u || w < 2u * window) { return tangent_out[1].v[w - window]; }
    return tangent_out[2].v[w - 2u * window];
}
void tangent_out_write(uint w, uint value) {
    if (WINDOWS_6 == 1u) { tangent_out[0].v[w] = value; return; }
    uint window = params.window[6];
    if (w < window) { tangent_out[0].v[w] = value; return; }
    if (WINDOWS_6 == 2u || w < 2u * window) { tangent_out[1].v[w - window] = value; return; }
    tangent_out[2].v[w - 2u * window] = value;
}
uint tangent_out_add(uint w, uint value) {
    if (WINDOWS_6 == 1u) { return atomicAdd(tangent_out[0].v[w], value); }
    uint window = params.window[6];
    if (w < window) { return atomicAdd(tangent_out[0].v[w], value); }
    if (WINDOWS_6 == 2u || w < 2u * window) { return atomicAdd(tangent_out[1].v[w - window], value); }
    return atomicAdd(tangent_out[2].v[w - 2u * window], value);
}

uint index_out_read(uint w) {
    if (WINDOWS_7 == 1u) { return index_out[0].v[w]; }
    uint window = params.window[7];
    if (w < window) { return index_out[0].v[w]; }
    if (WINDOWS_7 == 2u || w < 2u * window) { return index_out[1].v[w - window]; }
    return index_out[2].v[w - 2u * window];
}
void index_out_write(uint w, uint value) {
    if (WINDOWS_7 == 1u) { index_out[0].v[w] = value; return; }
    uint window = params.window[7];
    if (w < window) { index_out[0].v[w] = value; return; }
    if (WINDOWS_7 == 2u || w < 2u * window) { index_out[1].v[w - window] = value; return; }
    index_out[2].v[w - 2u * window] = value;
}
uint index_out_add(uint w, uint value) {
    if (WINDOWS_7 == 1u) { return atomicAdd(index_out[0].v[w], value); }
    uint window = params.window[7];
    if (w < window) { return atomicAdd(index_out[0].v[w], value); }
    if (WINDOWS_7 == 2u || w < 2u * window) { return atomicAdd(index_out[1].v[w - window], value); }
    return atomicAdd(index_out[2].v[w - 2u * window], value);
}

uint info_out_read(uint w) {
    if (WINDOWS_8 == 1u) { return info_out[0].v[w]; }
    uint window = params.window[8];
    if (w < window) { return info_out[0].v[w]; }
    if (WINDOWS_8 == 2u || w < 2u * window) { return info_out[1].v[w - window]; }
    return info_out[2].v[w - 2u * window];
}
void info_out_write(uint w, uint value) {
    if (WINDOWS_8 == 1u) { info_out[0].v[w] = value; return; }
    uint window = params.window[8];
    if (w < window) { info_out[0].v[w] = value; return; }
    if (WINDOWS_8 == 2u || w < 2u * window) { info_out[1].v[w - window] = value; return; }
    info_out[2].v[w - 2u * window] = value;
}
uint info_out_add(uint w, uint value) {
    if (WINDOWS_8 == 1u) { return atomicAdd(info_out[0].v[w], value); }
    uint window = params.window[8];
    if (w < window) { return atomicAdd(info_out[0].v[w], value); }
    if (WINDOWS_8 == 2u || w < 2u * window) { return atomicAdd(info_out[1].v[w - window], value); }
    return atomicAdd(info_out[2].v[w - 2u * window], value);
}

// Vertex scratch (binding 4), in words: unit normals 3V | adjacency offsets V+1 | slots 8V |
// split prefix V+1 | cursor V | scan chunk totals | 4 input-check reports. Face scratch (binding 5): records 4F |
// orientations F | adjacency corners 3F. Rust twin: `gpu::lengyel::ScratchLayout`.
uint NORMALS() { return 0u; }
uint OFFSETS() { return 3u * params.vertices; }
uint SLOTS() { return 4u * params.vertices + 1u; }
uint PREFIX() { return 12u * params.vertices + 1u; }
uint CURSOR() { return 13u * params.vertices + 2u; }
uint CHUNKS() { return 14u * params.vertices + 2u; }
// The input check's reports (count_corners, sort_normals), each the complement of the first
// offender (0: none): bad index, non-finite position, uv, normal.
uint PROBLEMS() { return CHUNKS() + (params.vertices + 1u + CHUNK - 1u) / CHUNK; }
uint RECORDS() { return 0u; }
uint ORIENTATIONS() { return 4u * params.faces; }
uint CORNERS() { return 5u * params.faces; }
// The mikktspace passes keep NORMALS, OFFSETS, PREFIX, CURSOR and CHUNKS (and CORNERS in the
// face scratch) where lengyel has them and use the lengyel SLOTS region (8V words) for the weld
// hash table (a power of two of at least 2V slots, under 4V), the welded vertex of each vertex and
// the welded adjacency's offsets and cursor. Face scratch: flags F | orientation F | neighbours 3F
// | CORNERS 3F | welded adjacency 3F | corner frames 4 per corner | group root and next member per
// welded-adjacency slot. Rust twin: `gpu::core::ScratchLayout`.
uint HASH() { return SLOTS(); }
uint hash_size() {
    uint x = 2u * params.vertices;
    return x <= 1u ? 1u : (1u << uint(findMSB(x - 1u) + 1));
}
uint WELD() { return HASH() + hash_size(); }
uint WELD_OFFSETS() { return WELD() + params.vertices; }
uint WELD_CURSOR() { return WELD_OFFSETS() + params.vertices + 1u; }
uint FLAGS() { return 0u; }
uint ORIENT() { return params.faces; }
uint NEIGHBORS() { return 2u * params.faces; }
uint WELDED_CORNERS() { return 8u * params.faces; }
uint FRAMES() { return 11u * params.faces; }
uint ROOT() { return 23u * params.faces; }
uint NEXT() { return 26u * params.faces; }

// info_out (binding 8): split count, fallback vertices, degenerate faces, mirrored faces, four
// problem reports (1 + the first offender, 0 for none, then its value: the bad index, or the
// bits of the non-finite coordinate) for indices, positions, uvs and normals, then for each
// split vertex the input vertex it copies. Rust twin: `gpu::info`.
#define INFO_SPLITS 0u
#define INFO_FALLBACKS 1u
#define INFO_DEGENERATE 2u
#define INFO_MIRRORED 3u
#define INFO_PROBLEMS 4u
#define INFO_REMAP 12u

float read_float(uint b, uint w) {
    switch (b) {
    case 1u: return uintBitsToFloat(position_in_read(w));
    case 2u: return uintBitsToFloat(uv_in_read(w));
    case 3u: return uintBitsToFloat(normal_in_read(w));
    case 4u: return uintBitsToFloat(vertex_scratch_read(w));
    case 5u: return uintBitsToFloat(face_scratch_read(w));
    }
    return 0.0;
}

// The index of corner c as stored, which may be out of range (count_corners reports it).
uint stored_index(uint c) {
    if ((INPUT_FLAGS & FLAG_INDICES_U16) != 0u) {
        uint word = index_in_read(params.index_offset + c / 2u);
        return (c & 1u) == 0u ? (word & 0xffffu) : (word >> 16u);
    }
    return index_in_read(params.index_offset + c);
}

// The vertex of corner c: an index past the last vertex reads as vertex 0, so no pass reads or
// writes out of bounds whatever the caller passed.
uint corner_vertex(uint c) {
    uint v = stored_index(c);
    return v < params.vertices ? v : 0u;
}

// The caller's attributes as stored (sort_normals reports non-finite ones) ...
vec3 stored_position(uint v) {
    uint w = params.position_offset + v * params.position_stride;
    return vec3(read_float(1u, w), read_float(1u, w + 1u), read_float(1u, w + 2u));
}

vec2 stored_uv(uint v) {
    uint w = params.uv_offset + v * params.uv_stride;
    vec2 uv = vec2(read_float(2u, w), read_float(2u, w + 1u));
    if ((INPUT_FLAGS & FLAG_UV_V_DOWN) != 0u) {
        precise float up = 1.0 - uv.y;
        uv.y = up;
    }
    return uv;
}

vec3 stored_normal(uint v) {
    uint w = params.normal_offset + v * params.normal_stride;
    return vec3(read_float(3u, w), read_float(3u, w + 1u), read_float(3u, w + 2u));
}

// ... and as the passes read them: a vector with a NaN or infinite coordinate reads as zero, so
// the outputs stay defined.

vec3 vertex_position(uint v) {
    vec3 p = stored_position(v);
    return finite_vector(p) ? p : vec3(0.0);
}

vec2 vertex_uv(uint v) {
    vec2 uv = stored_uv(v);
    return finite_vector(vec3(uv, 0.0)) ? uv : vec2(0.0);
}

vec3 input_normal(uint v) {
    vec3 n = stored_normal(v);
    return finite_vector(n) ? n : vec3(0.0);
}

vec3 unit_normal(uint v) {
    uint w = NORMALS() + 3u * v;
    return vec3(read_float(4u, w), read_float(4u, w + 1u), read_float(4u, w + 2u));
}

uint adjacency_offset(uint v) { return vertex_scratch_read(OFFSETS() + v); }
uint adjacency_corner(uint i) { return face_scratch_read(CORNERS() + i); }

vec4 face_record(uint f) {
    uint w = RECORDS() + 4u * f;
    return vec4(read_float(5u, w), read_float(5u, w + 1u), read_float(5u, w + 2u), read_float(5u, w + 3u));
}

float face_orientation(uint f) { return read_float(5u, ORIENTATIONS() + f); }

vec4 vertex_slot(uint v, uint slot) {
    uint w = SLOTS() + 8u * v + 4u * slot;
    return vec4(read_float(4u, w), read_float(4u, w + 1u), read_float(4u, w + 2u), read_float(4u, w + 3u));
}

void write_vec(uint b, uint w, vec4 value, uint n) {
    for (uint k = 0u; k < n; k++) {
        uint bits = floatBitsToUint(value[k]);
        switch (b) {
        case 4u: vertex_scratch_write(w + k, bits); break;
        case 5u: face_scratch_write(w + k, bits); break;
        case 6u: tangent_out_write(w + k, bits); break;
        }
    }
}
