// Shared by the three lengyel passes: the descriptor layout, the push constants and the float
// helpers. Rust twins: `gpu::lengyel::Binding` (bindings) and `gpu::lengyel::Params` (push
// constants); the helpers mirror `lengyel::dot` / `lengyel::cross` operation for operation.
//
// Every logical buffer is bound as an array of PARTS windows (9 bindings x 3 = 27 storage
// buffers, within lavapipe's maxPerStageDescriptorStorageBuffers of 32), each within the device's
// maxStorageBufferRange, so meshes larger than one binding work. Element i of a buffer indexed
// by vertex lives in window i / vertex_part at local index i % vertex_part (likewise faces,
// corners). Windows are selected with a switch over constant indices, so no descriptor
// indexing feature is needed (lavapipe has no non-uniform indexing).

#define PARTS 3

layout(local_size_x = 64) in;

layout(push_constant) uniform Params {
    uint base;        // first item (face or vertex) of this dispatch
    uint count;       // items in this dispatch
    uint total;       // faces (face passes) or vertices (vertex pass) in the mesh
    uint vertex_part; // vertices per window
    uint face_part;   // faces per window
    uint corner_part; // corners per window
} params;

layout(std430, set = 0, binding = 0) restrict buffer Indices { uint v[]; } indices[PARTS];       // 3 per face
layout(std430, set = 0, binding = 1) restrict buffer Positions { float v[]; } positions[PARTS];  // 3 per vertex
layout(std430, set = 0, binding = 2) restrict buffer Uvs { float v[]; } uvs[PARTS];              // 2 per vertex
layout(std430, set = 0, binding = 3) restrict buffer Normals { float v[]; } normals[PARTS];      // 3 per vertex, unit
layout(std430, set = 0, binding = 4) restrict buffer Records { vec4 v[]; } records[PARTS];       // FaceRecord: t, orientation
layout(std430, set = 0, binding = 5) restrict buffer Orientations { float v[]; } orientations[PARTS]; // per face
layout(std430, set = 0, binding = 6) restrict buffer Offsets { uint v[]; } offsets[PARTS];       // adjacency rows, vertices + 1
layout(std430, set = 0, binding = 7) restrict buffer Corners { uint v[]; } corners[PARTS];       // adjacency corners
layout(std430, set = 0, binding = 8) restrict buffer Slots { vec4 v[]; } slots[PARTS];           // VertexSlots: plus, minus

#define PART(i, per) ((i) / (per))
#define LOCAL(i, per) ((i) - ((i) / (per)) * (per))

// The element at local index L of window P of array NAME (a switch: see above).
#define READ_WINDOW(NAME, P, L) switch (P) { \
    case 0u: return NAME[0].v[L]; \
    case 1u: return NAME[1].v[L]; \
    case 2u: return NAME[2].v[L]; \
    }
#define WRITE_WINDOW(NAME, P, L, VALUE) switch (P) { \
    case 0u: NAME[0].v[L] = VALUE; break; \
    case 1u: NAME[1].v[L] = VALUE; break; \
    case 2u: NAME[2].v[L] = VALUE; break; \
    }

uint read_index(uint p, uint l) { READ_WINDOW(indices, p, l) return 0u; }
float read_position(uint p, uint l) { READ_WINDOW(positions, p, l) return 0.0; }
float read_uv(uint p, uint l) { READ_WINDOW(uvs, p, l) return 0.0; }
float read_normal(uint p, uint l) { READ_WINDOW(normals, p, l) return 0.0; }
vec4 read_record(uint p, uint l) { READ_WINDOW(records, p, l) return vec4(0.0); }
float read_orientation(uint p, uint l) { READ_WINDOW(orientations, p, l) return 0.0; }
uint read_offset(uint p, uint l) { READ_WINDOW(offsets, p, l) return 0u; }
uint read_corner(uint p, uint l) { READ_WINDOW(corners, p, l) return 0u; }

void write_record(uint face, vec4 value) {
    uint p = PART(face, params.face_part);
    uint l = LOCAL(face, params.face_part);
    WRITE_WINDOW(records, p, l, value)
}

void write_orientation(uint face, float value) {
    uint p = PART(face, params.face_part);
    uint l = LOCAL(face, params.face_part);
    WRITE_WINDOW(orientations, p, l, value)
}

// Slot 0 (the +1 group) or 1 (the -1 group) of vertex v.
void write_slot(uint v, uint slot, vec4 value) {
    uint p = PART(v, params.vertex_part);
    uint l = LOCAL(v, params.vertex_part) * 2u + slot;
    WRITE_WINDOW(slots, p, l, value)
}

uint face_index(uint face, uint k) {
    return read_index(PART(face, params.face_part), LOCAL(face, params.face_part) * 3u + k);
}

vec3 vertex_position(uint v) {
    uint p = PART(v, params.vertex_part);
    uint l = LOCAL(v, params.vertex_part) * 3u;
    return vec3(read_position(p, l), read_position(p, l + 1u), read_position(p, l + 2u));
}

vec2 vertex_uv(uint v) {
    uint p = PART(v, params.vertex_part);
    uint l = LOCAL(v, params.vertex_part) * 2u;
    return vec2(read_uv(p, l), read_uv(p, l + 1u));
}

vec3 vertex_normal(uint v) {
    uint p = PART(v, params.vertex_part);
    uint l = LOCAL(v, params.vertex_part) * 3u;
    return vec3(read_normal(p, l), read_normal(p, l + 1u), read_normal(p, l + 2u));
}

vec4 face_record(uint face) {
    return read_record(PART(face, params.face_part), LOCAL(face, params.face_part));
}

float face_orientation(uint face) {
    return read_orientation(PART(face, params.face_part), LOCAL(face, params.face_part));
}

uint adjacency_offset(uint v) {
    return read_offset(PART(v, params.vertex_part), LOCAL(v, params.vertex_part));
}

uint adjacency_corner(uint c) {
    return read_corner(PART(c, params.corner_part), LOCAL(c, params.corner_part));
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
