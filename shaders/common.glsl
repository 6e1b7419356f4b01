// Shared by every pass of both algorithms: bindings, push constants, word accessors, the
// checked input readers and float helpers. Rust twins: `gpu::bindings::Binding` and
// `gpu::bindings::Params`; the float helpers mirror `math::dot` and `math::cross` operation for
// operation.
//
// Every binding is a buffer of 32-bit words seen through PARTS windows of at most
// maxStorageBufferRange bytes (9 bindings x 3 windows = 27 storage buffers, within lavapipe's
// limit of 32 per stage). Word w of binding b lives in window w / window[b] (found by comparing). The caller's vertex
// streams are read word by word at (offset + vertex * stride), so interleaved layouts work.
// Windows are chosen by a switch over constant indices: no descriptor-indexing feature needed.

#include "generated/constants.glsl"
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

#include "math.glsl"

layout(local_size_x = 64) in;

#include "generated/params.glsl"

// The input's form, a specialisation constant so the usual form (u32 indices, v-up uvs) is
// compiled with neither branch: FLAG_* bits.
layout(constant_id = 9) const uint INPUT_FLAGS = 0u;

// The bindings (numbered in the generated contract). The caller's inputs are readonly.
layout(std430, set = 0, binding = 0) restrict readonly buffer B0 { uint v[]; } index_in[PARTS];
layout(std430, set = 0, binding = 1) restrict readonly buffer B1 { uint v[]; } position_in[PARTS];
layout(std430, set = 0, binding = 2) restrict readonly buffer B2 { uint v[]; } uv_in[PARTS];
layout(std430, set = 0, binding = 3) restrict readonly buffer B3 { uint v[]; } normal_in[PARTS];
layout(std430, set = 0, binding = 4) restrict buffer B4 { uint v[]; } vertex_scratch[PARTS];
layout(std430, set = 0, binding = 5) restrict buffer B5 { uint v[]; } face_scratch[PARTS];
layout(std430, set = 0, binding = 6) restrict buffer B6 { uint v[]; } tangent_out[PARTS];
layout(std430, set = 0, binding = 7) restrict buffer B7 { uint v[]; } index_out[PARTS];
layout(std430, set = 0, binding = 8) restrict buffer B8 { uint v[]; } info_out[PARTS];

// One accessor of word w of a binding: `ACCESS(word)` applied to the window that holds it. With
// one window (WINDOWS == 1, a specialisation constant) it is the plain access; otherwise the
// window is found by comparing w with the words per window.
#define WINDOWED(BUFFER, BINDING, WINDOWS, ACCESS) \
    if (WINDOWS == 1u) { ACCESS(BUFFER[0].v[w]); } \
    uint window = params.window[BINDING]; \
    if (w < window) { ACCESS(BUFFER[0].v[w]); } \
    if (WINDOWS == 2u || w < 2u * window) { ACCESS(BUFFER[1].v[w - window]); } \
    ACCESS(BUFFER[2].v[w - 2u * window]);
#define LOAD(word) return word
#define STORE(word) word = value; return
#define ATOMIC_ADD(word) return atomicAdd(word, value)
#define ATOMIC_MIN(word) return atomicMin(word, value)
#define ATOMIC_MAX(word) return atomicMax(word, value)
#define ATOMIC_COMPARE_SWAP(word) return atomicCompSwap(word, expected, value)

// The accessors the passes use: NAME_read(w), NAME_write(w, value) and the atomics, each
// returning the old value.
#define READER(NAME, BINDING, WINDOWS) \
    uint NAME##_read(uint w) { WINDOWED(NAME, BINDING, WINDOWS, LOAD) }
#define WRITER(NAME, BINDING, WINDOWS) \
    void NAME##_write(uint w, uint value) { WINDOWED(NAME, BINDING, WINDOWS, STORE) }
#define ATOMIC(NAME, OP, BINDING, WINDOWS, ACCESS) \
    uint NAME##_##OP(uint w, uint value) { WINDOWED(NAME, BINDING, WINDOWS, ACCESS) }

READER(index_in, INDEX_IN, WINDOWS_0)
READER(position_in, POSITION_IN, WINDOWS_1)
READER(uv_in, UV_IN, WINDOWS_2)
READER(normal_in, NORMAL_IN, WINDOWS_3)
READER(vertex_scratch, VERTEX_SCRATCH, WINDOWS_4)
WRITER(vertex_scratch, VERTEX_SCRATCH, WINDOWS_4)
ATOMIC(vertex_scratch, add, VERTEX_SCRATCH, WINDOWS_4, ATOMIC_ADD)
ATOMIC(vertex_scratch, min, VERTEX_SCRATCH, WINDOWS_4, ATOMIC_MIN)
ATOMIC(vertex_scratch, max, VERTEX_SCRATCH, WINDOWS_4, ATOMIC_MAX)
uint vertex_scratch_compare_swap(uint w, uint expected, uint value) {
    WINDOWED(vertex_scratch, VERTEX_SCRATCH, WINDOWS_4, ATOMIC_COMPARE_SWAP)
}
READER(face_scratch, FACE_SCRATCH, WINDOWS_5)
WRITER(face_scratch, FACE_SCRATCH, WINDOWS_5)
WRITER(tangent_out, TANGENT_OUT, WINDOWS_6)
READER(index_out, INDEX_OUT, WINDOWS_7)
WRITER(index_out, INDEX_OUT, WINDOWS_7)
WRITER(info_out, INFO_OUT, WINDOWS_8)
ATOMIC(info_out, add, INFO_OUT, WINDOWS_8, ATOMIC_ADD)

// Vertex scratch (binding 4), in words: unit normals 3V | adjacency offsets V+1 | slots 8V |
// split prefix V+1 | cursor V | scan chunk totals | 4 input-check reports. Face scratch (binding 5): records 4F |
// orientations F | adjacency corners 3F. Rust twin: `gpu::scratch::ScratchLayout`.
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
// welded-adjacency slot. Rust twin: `gpu::scratch::ScratchLayout`.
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

float read_float(uint b, uint w) {
    switch (b) {
    case POSITION_IN: return uintBitsToFloat(position_in_read(w));
    case UV_IN: return uintBitsToFloat(uv_in_read(w));
    case NORMAL_IN: return uintBitsToFloat(normal_in_read(w));
    case VERTEX_SCRATCH: return uintBitsToFloat(vertex_scratch_read(w));
    case FACE_SCRATCH: return uintBitsToFloat(face_scratch_read(w));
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
    return vec3(read_float(POSITION_IN, w), read_float(POSITION_IN, w + 1u), read_float(POSITION_IN, w + 2u));
}

vec2 stored_uv(uint v) {
    uint w = params.uv_offset + v * params.uv_stride;
    vec2 uv = vec2(read_float(UV_IN, w), read_float(UV_IN, w + 1u));
    if ((INPUT_FLAGS & FLAG_UV_V_DOWN) != 0u) {
        precise float up = 1.0 - uv.y;
        uv.y = up;
    }
    return uv;
}

vec3 stored_normal(uint v) {
    uint w = params.normal_offset + v * params.normal_stride;
    return vec3(read_float(NORMAL_IN, w), read_float(NORMAL_IN, w + 1u), read_float(NORMAL_IN, w + 2u));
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
    return vec3(read_float(VERTEX_SCRATCH, w), read_float(VERTEX_SCRATCH, w + 1u), read_float(VERTEX_SCRATCH, w + 2u));
}

uint adjacency_offset(uint v) { return vertex_scratch_read(OFFSETS() + v); }
uint adjacency_corner(uint i) { return face_scratch_read(CORNERS() + i); }

vec4 face_record(uint f) {
    uint w = RECORDS() + 4u * f;
    return vec4(read_float(FACE_SCRATCH, w), read_float(FACE_SCRATCH, w + 1u), read_float(FACE_SCRATCH, w + 2u), read_float(FACE_SCRATCH, w + 3u));
}

float face_orientation(uint f) { return read_float(FACE_SCRATCH, ORIENTATIONS() + f); }

vec4 vertex_slot(uint v, uint slot) {
    uint w = SLOTS() + 8u * v + 4u * slot;
    return vec4(read_float(VERTEX_SCRATCH, w), read_float(VERTEX_SCRATCH, w + 1u), read_float(VERTEX_SCRATCH, w + 2u), read_float(VERTEX_SCRATCH, w + 3u));
}

void write_vec(uint b, uint w, vec4 value, uint n) {
    for (uint k = 0u; k < n; k++) {
        uint bits = floatBitsToUint(value[k]);
        switch (b) {
        case VERTEX_SCRATCH: vertex_scratch_write(w + k, bits); break;
        case FACE_SCRATCH: face_scratch_write(w + k, bits); break;
        case TANGENT_OUT: tangent_out_write(w + k, bits); break;
        }
    }
}
