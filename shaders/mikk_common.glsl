// Shared by the mikktspace passes (after common.glsl): face flags, the weld key, the face
// vectors and the corner contribution. Rust twins in src/mikktspace.rs, operation for operation.

// mikktspace::EXACT_LIMIT.
#define EXACT_LIMIT 64u
// mikktspace::SIMPLE_MARGIN.
#define SIMPLE_MARGIN 1e-3
// f32::MIN_POSITIVE: mikktspace::not_zero.
#define FLT_MIN_NORMAL 1.17549435e-38

bool not_zero(float x) { return abs(x) > FLT_MIN_NORMAL; }

// mikktspace::weld_key word k: -0.0 counts as 0.0.
uint canonical(float x) {
    uint bits = floatBitsToUint(x);
    return bits == 0x80000000u ? 0u : bits;
}

// mikktspace::WeldNormals: the input normal's bits where it can be normalised (finite and not
// zero), the unit normal's where sort_normals repaired it.
vec3 weld_normal(uint v) {
    vec3 n = input_normal(v);
    return n != vec3(0.0) ? n : unit_normal(v);
}

uint weld_key(uint v, uint k) {
    if (k < 3u) {
        return canonical(vertex_position(v)[k]);
    }
    if (k < 6u) {
        return canonical(weld_normal(v)[k - 3u]);
    }
    return canonical(vertex_uv(v)[k - 6u]);
}

bool same_key(uint a, uint b) {
    for (uint k = 0u; k < 8u; k++) {
        if (weld_key(a, k) != weld_key(b, k)) {
            return false;
        }
    }
    return true;
}

// The hash of a weld key (FNV-style mixing of its eight words).
uint key_hash(uint v) {
    uint h = 0x811C9DC5u;
    for (uint k = 0u; k < 8u; k++) {
        h = (h ^ weld_key(v, k)) * 0x9E3779B1u;
        h ^= h >> 15;
    }
    return h;
}

uint welded(uint v) { return vertex_scratch_read(WELD() + v); }
uint welded_corner(uint c) { return welded(corner_vertex(c)); }
uint welded_offset(uint w) { return vertex_scratch_read(WELD_OFFSETS() + w); }
uint welded_adjacent(uint slot) { return face_scratch_read(WELDED_CORNERS() + slot); }
uint face_flags(uint f) { return face_scratch_read(FLAGS() + f); }
bool face_preserving(uint f) { return face_scratch_read(ORIENT() + f) != 0u; }
uint neighbor(uint f, uint edge) { return face_scratch_read(NEIGHBORS() + 3u * f + edge); }

// The corner (0, 1 or 2) of face f at welded vertex w: mikktspace::corner_at.
uint corner_at(uint f, uint w) {
    if (welded_corner(3u * f) == w) {
        return 0u;
    }
    return welded_corner(3u * f + 1u) == w ? 1u : 2u;
}

// The positions and UVs of face f's three corners, each input word read once (on lavapipe every
// buffer read is a loop over the lanes, so the passes read each word only once).
struct Face {
    vec3 p0;
    vec3 p1;
    vec3 p2;
    vec2 t0;
    vec2 t1;
    vec2 t2;
};

Face load_face(uint f) {
    uint v0 = corner_vertex(3u * f);
    uint v1 = corner_vertex(3u * f + 1u);
    uint v2 = corner_vertex(3u * f + 2u);
    return Face(vertex_position(v0), vertex_position(v1), vertex_position(v2), vertex_uv(v0),
                vertex_uv(v1), vertex_uv(v2));
}

// mikktspace::face_info: flags, and the signed unit tangent and bitangent (zero when absent).
uint face_vectors_of(Face face, out vec3 os_out, out vec3 ot_out) {
    os_out = vec3(0.0);
    ot_out = vec3(0.0);
    vec3 p0 = face.p0;
    vec3 p1 = face.p1;
    vec3 p2 = face.p2;
    if (p0 == p1 || p0 == p2 || p1 == p2) {
        return DEGENERATE | GROUP_WITH_ANY;
    }
    vec2 t0 = face.t0;
    vec2 t1v = face.t1;
    vec2 t2v = face.t2;
    precise float s1 = t1v.x - t0.x;
    precise float t1 = t1v.y - t0.y;
    precise float s2 = t2v.x - t0.x;
    precise float t2 = t2v.y - t0.y;
    precise vec3 d1 = p1 - p0;
    precise vec3 d2 = p2 - p0;
    precise float area = s1 * t2 - t1 * s2;
    precise vec3 os = d1 * t2 - d2 * t1;
    precise vec3 ot = d2 * s1 - d1 * s2;
    uint flags = area > 0.0 ? PRESERVING : 0u;
    if (!(not_zero(area) && finite3(os) && finite3(ot))) {
        return flags | GROUP_WITH_ANY;
    }
    float sign = area > 0.0 ? 1.0 : -1.0;
    vec3 os_unit;
    vec3 ot_unit;
    bool has_os = normalized(os, os_unit);
    bool has_ot = normalized(ot, ot_unit);
    if (has_os) {
        os_out = os_unit * sign;
    }
    if (has_ot) {
        ot_out = ot_unit * sign;
    }
    precise float magnitude_s = dot3(os, os_unit) / abs(area);
    precise float magnitude_t = dot3(ot, ot_unit) / abs(area);
    if (!(has_os && not_zero(magnitude_s) && has_ot && not_zero(magnitude_t))) {
        flags |= GROUP_WITH_ANY;
    }
    return flags;
}

uint face_vectors(uint f, out vec3 os_out, out vec3 ot_out) {
    return face_vectors_of(load_face(f), os_out, ot_out);
}

// mikktspace::project.
vec3 project(vec3 n, vec3 v) {
    precise vec3 projected = v - n * dot3(n, v);
    vec3 unit;
    return normalized(projected, unit) ? unit : projected;
}

// mikktspace::corner_cosine: the cosine between e1 and e2 projected onto the plane of n, from
// the unnormalised projections where the product of their squared lengths is in
// [NORMALIZE_MIN, NORMALIZE_MAX], else from the normalised ones.
float corner_cosine(vec3 n, vec3 e1, vec3 e2) {
    precise vec3 q1 = e1 - n * dot3(n, e1);
    precise vec3 q2 = e2 - n * dot3(n, e2);
    precise float product = dot3(q1, q1) * dot3(q2, q2);
    if (product >= NORMALIZE_MIN && product <= NORMALIZE_MAX) {
        precise float inverse = 1.0 / sqrt(product);
        precise float c = dot3(q1, q2) * inverse;
        return c;
    }
    return dot3(project(n, e1), project(n, e2));
}

// mikktspace::arc_cosine (Abramowitz and Stegun 4.4.46), in place of the device's acos.
float arc_cosine(float x) {
    const float A[8] = float[8](1.5707963, -0.2145988, 0.08897899, -0.050174303, 0.03089188,
                                -0.017088126, 0.00667009, -0.0012624911);
    float a = abs(x);
    precise float p = A[7];
    for (int k = 6; k >= 0; k--) {
        p = p * a + A[k];
    }
    precise float r = sqrt(1.0 - a) * p;
    return x < 0.0 ? 3.14159265 - r : r;
}

// mikktspace::corner_contribution: the projected tangent os weighted by the corner angle of
// the face's corner k, measured in the plane of n (xyz), and the angle (w).
vec4 corner_contribution(vec3 os, vec3 n, Face face, uint k) {
    vec3 p1 = k == 0u ? face.p0 : k == 1u ? face.p1 : face.p2;
    vec3 p0 = k == 0u ? face.p2 : k == 1u ? face.p0 : face.p1;
    vec3 p2 = k == 0u ? face.p1 : k == 1u ? face.p2 : face.p0;
    precise vec3 e1 = p0 - p1;
    precise vec3 e2 = p2 - p1;
    float c = corner_cosine(n, e1, e2);
    c = isnan(c) ? 0.0 : clamp(c, -1.0, 1.0);
    float angle = arc_cosine(c);
    precise vec3 r = project(n, os) * angle;
    return vec4(r, angle);
}

// mikktspace::CANCELLED.
#define CANCELLED 1e-4

// mikktspace::final_tangent.
bool final_tangent(vec3 n, vec4 sum, out vec3 result) {
    result = vec3(0.0);
    vec3 t = sum.xyz;
    float scale = max_abs3(t);
    precise float limit = CANCELLED * sum.w;
    if (!(finite3(t) && scale > 0.0 && scale > limit)) {
        return false;
    }
    precise vec3 s = t / scale;
    precise vec3 projected = s - n * dot3(n, s);
    precise float threshold = dot3(s, s) * 1e-12;
    if (dot3(projected, projected) > threshold) {
        return normalized(projected, result);
    }
    return false;
}

vec4 corner_frame(uint c) {
    uint w = FRAMES() + 4u * c;
    return vec4(read_float(FACE_SCRATCH, w), read_float(FACE_SCRATCH, w + 1u), read_float(FACE_SCRATCH, w + 2u), read_float(FACE_SCRATCH, w + 3u));
}
uint corner_group(uint c) { return face_scratch_read(FRAMES() + 4u * c + 3u); }
void write_frame(uint c, vec3 t, uint group) {
    write_vec(FACE_SCRATCH, FRAMES() + 4u * c, vec4(t, 0.0), 3u);
    face_scratch_write(FRAMES() + 4u * c + 3u, group);
}

// Whether input vertex v is the only member of its welded vertex (mikktspace::assemble).
bool welded_alone(uint v) {
    return welded(v) == v
        && welded_offset(v + 1u) - welded_offset(v) == adjacency_offset(v + 1u) - adjacency_offset(v);
}

// The earlier corner of vertex v (row position j of its adjacency row at start) in the same
// group as that corner, or 0xFFFFFFFF. A group word names its first corner's welded slot, so a
// vertex alone in its welded vertex finds it at once; degenerate corners (GROUP_ID) compare
// with the first earlier degenerate corner; otherwise the earlier corners are searched.
uint earlier_in_group(uint v, bool alone, uint start, uint j) {
    uint c = adjacency_corner(start + j);
    uint group = corner_group(c);
    uint id = group & GROUP_ID;
    if (alone && id != GROUP_ID) {
        uint leader = welded_adjacent(id);
        return leader != c ? leader : 0xFFFFFFFFu;
    }
    for (uint i = 0u; i < j; i++) {
        uint earlier = adjacency_corner(start + i);
        if (corner_group(earlier) == group) {
            return earlier;
        }
    }
    return 0xFFFFFFFFu;
}
