// Shared by every lengyel pass: bindings, push constants, word accessors and float helpers.
// Rust twins: `gpu::lengyel::Binding` and `gpu::lengyel::Params`; the float helpers mirror
// `lengyel::dot` and `lengyel::cross` operation for operation.
//
// Every binding is a buffer of 32-bit words seen through PARTS windows of at most
// maxStorageBufferRange bytes (9 bindings x 3 windows = 27 storage buffers, within lavapipe's
// limit of 32 per stage). Word w of binding b lives in window w / window[b]. The caller's vertex
// streams are read word by word at (offset + vertex * stride), so interleaved layouts work.
// Windows are chosen by a switch over constant indices: no descriptor-indexing feature needed.

#define PARTS 3
// Windows per binding this pipeline was built for: 1 (the usual case, compiled without the window
// arithmetic) or PARTS. A specialization constant, so the unused path is compiled out.
layout(constant_id = 0) const uint WINDOWS = PARTS;
#define CHUNK 256u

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
    if (WINDOWS == 1u) { return index_in[0].v[w]; }
    uint p = w / params.window[0]; uint l = w - p * params.window[0];
    switch (p) { case 0u: return index_in[0].v[l]; case 1u: return index_in[1].v[l]; case 2u: return index_in[2].v[l]; }
    return 0u;
}
void index_in_write(uint w, uint value) {
    if (WINDOWS == 1u) { index_in[0].v[w] = value; return; }
    uint p = w / params.window[0]; uint l = w - p * params.window[0];
    switch (p) { case 0u: index_in[0].v[l] = value; break; case 1u: index_in[1].v[l] = value; break; case 2u: index_in[2].v[l] = value; break; }
}
uint index_in_add(uint w, uint value) {
    if (WINDOWS == 1u) { return atomicAdd(index_in[0].v[w], value); }
    uint p = w / params.window[0]; uint l = w - p * params.window[0];
    switch (p) { case 0u: return atomicAdd(index_in[0].v[l], value); case 1u: return atomicAdd(index_in[1].v[l], value); case 2u: return atomicAdd(index_in[2].v[l], value); }
    return 0u;
}

uint position_in_read(uint w) {
    if (WINDOWS == 1u) { return position_in[0].v[w]; }
    uint p = w / params.window[1]; uint l = w - p * params.window[1];
    switch (p) { case 0u: return position_in[0].v[l]; case 1u: return position_in[1].v[l]; case 2u: return position_in[2].v[l]; }
    return 0u;
}
void position_in_write(uint w, uint value) {
    if (WINDOWS == 1u) { position_in[0].v[w] = value; return; }
    uint p = w / params.window[1]; uint l = w - p * params.window[1];
    switch (p) { case 0u: position_in[0].v[l] = value; break; case 1u: position_in[1].v[l] = value; break; case 2u: position_in[2].v[l] = value; break; }
}
uint position_in_add(uint w, uint value) {
    if (WINDOWS == 1u) { return atomicAdd(position_in[0].v[w], value); }
    uint p = w / params.window[1]; uint l = w - p * params.window[1];
    switch (p) { case 0u: return atomicAdd(position_in[0].v[l], value); case 1u: return atomicAdd(position_in[1].v[l], value); case 2u: return atomicAdd(position_in[2].v[l], value); }
    return 0u;
}

uint uv_in_read(uint w) {
    if (WINDOWS == 1u) { return uv_in[0].v[w]; }
    uint p = w / params.window[2]; uint l = w - p * params.window[2];
    switch (p) { case 0u: return uv_in[0].v[l]; case 1u: return uv_in[1].v[l]; case 2u: return uv_in[2].v[l]; }
    return 0u;
}
void uv_in_write(uint w, uint value) {
    if (WINDOWS == 1u) { uv_in[0].v[w] = value; return; }
    uint p = w / params.window[2]; uint l = w - p * params.window[2];
    switch (p) { case 0u: uv_in[0].v[l] = value; break; case 1u: uv_in[1].v[l] = value; break; case 2u: uv_in[2].v[l] = value; break; }
}
uint uv_in_add(uint w, uint value) {
    if (WINDOWS == 1u) { return atomicAdd(uv_in[0].v[w], value); }
    uint p = w / params.window[2]; uint l = w - p * params.window[2];
    switch (p) { case 0u: return atomicAdd(uv_in[0].v[l], value); case 1u: return atomicAdd(uv_in[1].v[l], value); case 2u: return atomicAdd(uv_in[2].v[l], value); }
    return 0u;
}

uint normal_in_read(uint w) {
    if (WINDOWS == 1u) { return normal_in[0].v[w]; }
    uint p = w / params.window[3]; uint l = w - p * params.window[3];
    switch (p) { case 0u: return normal_in[0].v[l]; case 1u: return normal_in[1].v[l]; case 2u: return normal_in[2].v[l]; }
    return 0u;
}
void normal_in_write(uint w, uint value) {
    if (WINDOWS == 1u) { normal_in[0].v[w] = value; return; }
    uint p = w / params.window[3]; uint l = w - p * params.window[3];
    switch (p) { case 0u: normal_in[0].v[l] = value; break; case 1u: normal_in[1].v[l] = value; break; case 2u: normal_in[2].v[l] = value; break; }
}
uint normal_in_add(uint w, uint value) {
    if (WINDOWS == 1u) { return atomicAdd(normal_in[0].v[w], value); }
    uint p = w / params.window[3]; uint l = w - p * params.window[3];
    switch (p) { case 0u: return atomicAdd(normal_in[0].v[l], value); case 1u: return atomicAdd(normal_in[1].v[l], value); case 2u: return atomicAdd(normal_in[2].v[l], value); }
    return 0u;
}

uint vertex_scratch_read(uint w) {
    if (WINDOWS == 1u) { return vertex_scratch[0].v[w]; }
    uint p = w / params.window[4]; uint l = w - p * params.window[4];
    switch (p) { case 0u: return vertex_scratch[0].v[l]; case 1u: return vertex_scratch[1].v[l]; case 2u: return vertex_scratch[2].v[l]; }
    return 0u;
}
void vertex_scratch_write(uint w, uint value) {
    if (WINDOWS == 1u) { vertex_scratch[0].v[w] = value; return; }
    uint p = w / params.window[4]; uint l = w - p * params.window[4];
    switch (p) { case 0u: vertex_scratch[0].v[l] = value; break; case 1u: vertex_scratch[1].v[l] = value; break; case 2u: vertex_scratch[2].v[l] = value; break; }
}
uint vertex_scratch_compare_swap(uint w, uint expected, uint value) {
    if (WINDOWS == 1u) { return atomicCompSwap(vertex_scratch[0].v[w], expected, value); }
    uint p = w / params.window[4]; uint l = w - p * params.window[4];
    switch (p) { case 0u: return atomicCompSwap(vertex_scratch[0].v[l], expected, value); case 1u: return atomicCompSwap(vertex_scratch[1].v[l], expected, value); case 2u: return atomicCompSwap(vertex_scratch[2].v[l], expected, value); }
    return 0u;
}
uint vertex_scratch_min(uint w, uint value) {
    if (WINDOWS == 1u) { return atomicMin(vertex_scratch[0].v[w], value); }
    uint p = w / params.window[4]; uint l = w - p * params.window[4];
    switch (p) { case 0u: return atomicMin(vertex_scratch[0].v[l], value); case 1u: return atomicMin(vertex_scratch[1].v[l], value); case 2u: return atomicMin(vertex_scratch[2].v[l], value); }
    return 0u;
}
uint vertex_scratch_add(uint w, uint value) {
    if (WINDOWS == 1u) { return atomicAdd(vertex_scratch[0].v[w], value); }
    uint p = w / params.window[4]; uint l = w - p * params.window[4];
    switch (p) { case 0u: return atomicAdd(vertex_scratch[0].v[l], value); case 1u: return atomicAdd(vertex_scratch[1].v[l], value); case 2u: return atomicAdd(vertex_scratch[2].v[l], value); }
    return 0u;
}

uint face_scratch_read(uint w) {
    if (WINDOWS == 1u) { return face_scratch[0].v[w]; }
    uint p = w / params.window[5]; uint l = w - p * params.window[5];
    switch (p) { case 0u: return face_scratch[0].v[l]; case 1u: return face_scratch[1].v[l]; case 2u: return face_scratch[2].v[l]; }
    return 0u;
}
void face_scratch_write(uint w, uint value) {
    if (WINDOWS == 1u) { face_scratch[0].v[w] = value; return; }
    uint p = w / params.window[5]; uint l = w - p * params.window[5];
    switch (p) { case 0u: face_scratch[0].v[l] = value; break; case 1u: face_scratch[1].v[l] = value; break; case 2u: face_scratch[2].v[l] = value; break; }
}
uint face_scratch_add(uint w, uint value) {
    if (WINDOWS == 1u) { return atomicAdd(face_scratch[0].v[w], value); }
    uint p = w / params.window[5]; uint l = w - p * params.window[5];
    switch (p) { case 0u: return atomicAdd(face_scratch[0].v[l], value); case 1u: return atomicAdd(face_scratch[1].v[l], value); case 2u: return atomicAdd(face_scratch[2].v[l], value); }
    return 0u;
}

uint tangent_out_read(uint w) {
    if (WINDOWS == 1u) { return tangent_out[0].v[w]; }
    uint p = w / params.window[6]; uint l = w - p * params.window[6];
    switch (p) { case 0u: return tangent_out[0].v[l]; case 1u: return tangent_out[1].v[l]; case 2u: return tangent_out[2].v[l]; }
    return 0u;
}
void tangent_out_write(uint w, uint value) {
    if (WINDOWS == 1u) { tangent_out[0].v[w] = value; return; }
    uint p = w / params.window[6]; uint l = w - p * params.window[6];
    switch (p) { case 0u: tangent_out[0].v[l] = value; break; case 1u: tangent_out[1].v[l] = value; break; case 2u: tangent_out[2].v[l] = value; break; }
}
uint tangent_out_add(uint w, uint value) {
    if (WINDOWS == 1u) { return atomicAdd(tangent_out[0].v[w], value); }
    uint p = w / params.window[6]; uint l = w - p * params.window[6];
    switch (p) { case 0u: return atomicAdd(tangent_out[0].v[l], value); case 1u: return atomicAdd(tangent_out[1].v[l], value); case 2u: return atomicAdd(tangent_out[2].v[l], value); }
    return 0u;
}

uint index_out_read(uint w) {
    if (WINDOWS == 1u) { return index_out[0].v[w]; }
    uint p = w / params.window[7]; uint l = w - p * params.window[7];
    switch (p) { case 0u: return index_out[0].v[l]; case 1u: return index_out[1].v[l]; case 2u: return index_out[2].v[l]; }
    return 0u;
}
void index_out_write(uint w, uint value) {
    if (WINDOWS == 1u) { index_out[0].v[w] = value; return; }
    uint p = w / params.window[7]; uint l = w - p * params.window[7];
    switch (p) { case 0u: index_out[0].v[l] = value; break; case 1u: index_out[1].v[l] = value; break; case 2u: index_out[2].v[l] = value; break; }
}
uint index_out_add(uint w, uint value) {
    if (WINDOWS == 1u) { return atomicAdd(index_out[0].v[w], value); }
    uint p = w / params.window[7]; uint l = w - p * params.window[7];
    switch (p) { case 0u: return atomicAdd(index_out[0].v[l], value); case 1u: return atomicAdd(index_out[1].v[l], value); case 2u: return atomicAdd(index_out[2].v[l], value); }
    return 0u;
}

uint info_out_read(uint w) {
    if (WINDOWS == 1u) { return info_out[0].v[w]; }
    uint p = w / params.window[8]; uint l = w - p * params.window[8];
    switch (p) { case 0u: return info_out[0].v[l]; case 1u: return info_out[1].v[l]; case 2u: return info_out[2].v[l]; }
    return 0u;
}
void info_out_write(uint w, uint value) {
    if (WINDOWS == 1u) { info_out[0].v[w] = value; return; }
    uint p = w / params.window[8]; uint l = w - p * params.window[8];
    switch (p) { case 0u: info_out[0].v[l] = value; break; case 1u: info_out[1].v[l] = value; break; case 2u: info_out[2].v[l] = value; break; }
}
uint info_out_add(uint w, uint value) {
    if (WINDOWS == 1u) { return atomicAdd(info_out[0].v[w], value); }
    uint p = w / params.window[8]; uint l = w - p * params.window[8];
    switch (p) { case 0u: return atomicAdd(info_out[0].v[l], value); case 1u: return atomicAdd(info_out[1].v[l], value); case 2u: return atomicAdd(info_out[2].v[l], value); }
    return 0u;
}

// Vertex scratch (binding 4), in words: unit normals 3V | adjacency offsets V+1 | slots 8V |
// split prefix V+1 | cursor V | scan chunk totals. Face scratch (binding 5): records 4F |
// orientations F | adjacency corners 3F. Rust twin: `gpu::lengyel::ScratchLayout`.
uint NORMALS() { return 0u; }
uint OFFSETS() { return 3u * params.vertices; }
uint SLOTS() { return 4u * params.vertices + 1u; }
uint PREFIX() { return 12u * params.vertices + 1u; }
uint CURSOR() { return 13u * params.vertices + 2u; }
uint CHUNKS() { return 14u * params.vertices + 2u; }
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

// info_out (binding 8): split count, fallback vertices, degenerate faces, mirrored faces, then
// for each split vertex the input vertex it copies.
#define INFO_SPLITS 0u
#define INFO_FALLBACKS 1u
#define INFO_DEGENERATE 2u
#define INFO_MIRRORED 3u
#define INFO_REMAP 4u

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

uint corner_vertex(uint c) { return index_in_read(params.index_offset + c); }

vec3 vertex_position(uint v) {
    uint w = params.position_offset + v * params.position_stride;
    return vec3(read_float(1u, w), read_float(1u, w + 1u), read_float(1u, w + 2u));
}

vec2 vertex_uv(uint v) {
    uint w = params.uv_offset + v * params.uv_stride;
    return vec2(read_float(2u, w), read_float(2u, w + 1u));
}

vec3 input_normal(uint v) {
    uint w = params.normal_offset + v * params.normal_stride;
    return vec3(read_float(3u, w), read_float(3u, w + 1u), read_float(3u, w + 2u));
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

// lengyel::dot: summed left to right.
float dot3(vec3 a, vec3 b) {
    precise float r = a.x * b.x + a.y * b.y + a.z * b.z;
    return r;
}

// lengyel::cross.
vec3 cross3(vec3 a, vec3 b) {
    precise vec3 r = vec3(a.y * b.z - b.y * a.z, a.z * b.x - b.z * a.x, a.x * b.y - b.x * a.y);
    return r;
}

bool finite3(vec3 v) { return !any(isinf(v)) && !any(isnan(v)); }

// lengyel::max_abs.
float max_abs3(vec3 v) { return max(max(abs(v.x), abs(v.y)), abs(v.z)); }

// lengyel::normalized: divide by the largest component, then by the length; false for a zero or
// non-finite vector.
bool normalized(vec3 v, out vec3 result) {
    float scale = max_abs3(v);
    if (finite3(v) && scale > 0.0) {
        precise vec3 s = v / scale;
        precise float length_squared = dot3(s, s);
        precise vec3 r = s / sqrt(length_squared);
        result = r;
        return true;
    }
    result = vec3(0.0);
    return false;
}


// lengyel::fallback_tangent (Duff et al. 2017).
vec3 fallback_tangent(vec3 n) {
    float sign = n.z >= 0.0 ? 1.0 : -1.0;
    precise float a = -1.0 / (sign + n.z);
    precise float b = n.x * n.y * a;
    precise vec3 r = vec3(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x);
    return r;
}
