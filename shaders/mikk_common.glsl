// Shared by the mikktspace passes (after common.glsl): face flags, the weld key, the face
// vectors and the corner contribution. Rust twins in src/mikktspace.rs, operation for operation.

// mikktspace::EXACT_LIMIT.
#define EXACT_LIMIT 64u
// mikktspace::SIMPLE_MARGIN.
#define SIMPLE_MARGIN 1e-3
// mikktspace::STEADY, 2^-12.
#define STEADY 0.000244140625
// mikktspace::OPPOSITE_COSINE_SQUARED, 1 - 2^-22.
#define OPPOSITE_COSINE_SQUARED 0.999999761581420898
// f32::MIN_POSITIVE: mikktspace::not_zero.
#define FLT_MIN_NORMAL 1.17549435e-38

bool not_zero(float x) { return abs(x) > FLT_MIN_NORMAL; }

// mikktspace::weld_key word k: -0.0 counts as 0.0.
uint canonical(float x) {
    uint bits = floatBitsToUint(x);
    return bits == 0x80000000u ? 0u : bits;
}

// Whether an input normal is zero (each word 0.0 or -0.0), read from its bits: a float
// comparison may take a subnormal for zero on a device that flushes them.
bool zero_normal(vec3 n) {
    return (canonical(n.x) | canonical(n.y) | canonical(n.z)) == 0u;
}

// mikktspace::WeldNormals::direction: the input normal where it can be normalised (not zero),
// the unit normal where sort_normals repaired it.
vec3 weld_normal(uint v) {
    vec3 n = input_normal(v);
    return !zero_normal(n) ? n : unit_normal(v);
}

// mikktspace::ZERO_NORMAL: NaN bits, which no (finite) input normal has.
const uint ZERO_NORMAL = 0x7FC00000u;

uint weld_key(uint v, uint k) {
    if (k < 3u) {
        return canonical(vertex_position(v)[k]);
    }
    if (k < 6u) {
        // mikktspace::WeldNormals: the input normal's bits; a zero one (repaired over this
        // vertex's faces) gives a key of its own, ZERO_NORMAL and the vertex's number.
        vec3 n = input_normal(v);
        if (zero_normal(n)) {
            return k == 3u ? ZERO_NORMAL : (k == 4u ? v : 0u);
        }
        return canonical(n[k - 3u]);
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
    precise float magnitude_s = divide(dot3(os, os_unit), abs(area));
    precise float magnitude_t = divide(dot3(ot, ot_unit), abs(area));
    if (!(has_os && not_zero(magnitude_s) && has_ot && not_zero(magnitude_t))) {
        flags |= GROUP_WITH_ANY;
    }
    return flags;
}

uint face_vectors(uint f, out vec3 os_out, out vec3 ot_out) {
    return face_vectors_of(load_face(f), os_out, ot_out);
}

// mikktspace::signed_face_vectors: os and ot before normalisation, times the sign of the area.
void signed_face_vectors(Face face, out vec3 os_out, out vec3 ot_out) {
    precise float s1 = face.t1.x - face.t0.x;
    precise float t1 = face.t1.y - face.t0.y;
    precise float s2 = face.t2.x - face.t0.x;
    precise float t2 = face.t2.y - face.t0.y;
    precise vec3 d1 = face.p1 - face.p0;
    precise vec3 d2 = face.p2 - face.p0;
    precise float area = s1 * t2 - t1 * s2;
    precise vec3 os = d1 * t2 - d2 * t1;
    precise vec3 ot = d2 * s1 - d1 * s2;
    os_out = area > 0.0 ? os : -os;
    ot_out = area > 0.0 ? ot : -ot;
}

// mikktspace::exact_projection: o on the plane of n (any length) up to a positive factor, from
// additions, subtractions and multiplications only.
vec3 exact_projection(vec3 n, vec3 o) {
    vec3 ns = power_of_two_scaled(n);
    vec3 os = power_of_two_scaled(o);
    precise vec3 q = os * dot3(ns, ns) - ns * dot3(ns, os);
    return power_of_two_scaled(q);
}

// mikktspace::opposite: MikkTSpace's "exactly opposite" from exact operations.
bool opposite(vec3 a, vec3 b) {
    precise float d = dot3(a, b);
    precise float square = d * d;
    precise float lengths = dot3(a, a) * dot3(b, b);
    precise float limit = OPPOSITE_COSINE_SQUARED * lengths;
    return d < 0.0 && square >= limit;
}

// mikktspace::project: normalised, zero where the projection vanishes (math::VANISHING).
vec3 project(vec3 n, vec3 v) {
    precise vec3 projected = v - n * dot3(n, v);
    precise float limit = dot3(v, v) * VANISHING;
    vec3 unit;
    return dot3(projected, projected) > limit && normalized(projected, unit) ? unit : vec3(0.0);
}

// mikktspace::steady_direction: normalised where the projection is steady (longer than 1/64 of
// the vector), else zero: what the simple-group test reads.
vec3 steady_direction(vec3 n, vec3 v) {
    precise vec3 projected = v - n * dot3(n, v);
    precise float limit = dot3(v, v) * STEADY;
    vec3 unit;
    return dot3(projected, projected) > limit && normalized(projected, unit) ? unit : vec3(0.0);
}

// mikktspace::corner_cosine: the cosine between e1 and e2 projected onto the plane of n, from
// the unnormalised projections where the product of their squared lengths is in
// [NORMALIZE_MIN, NORMALIZE_MAX], else from the normalised ones; 0 where either vanishes.
float corner_cosine(vec3 n, vec3 e1, vec3 e2) {
    precise vec3 q1 = e1 - n * dot3(n, e1);
    precise vec3 q2 = e2 - n * dot3(n, e2);
    precise float q1q1 = dot3(q1, q1);
    precise float q2q2 = dot3(q2, q2);
    precise float limit1 = dot3(e1, e1) * VANISHING;
    precise float limit2 = dot3(e2, e2) * VANISHING;
    if (q1q1 <= limit1 || q2q2 <= limit2) {
        return 0.0;
    }
    precise float product = q1q1 * q2q2;
    if (product >= NORMALIZE_MIN && product <= NORMALIZE_MAX) {
        precise float inverse = divide(1.0, square_root(product));
        precise float c = dot3(q1, q2) * inverse;
        return c;
    }
    vec3 u1;
    vec3 u2;
    if (!normalized(q1, u1)) {
        u1 = q1;
    }
    if (!normalized(q2, u2)) {
        u2 = q2;
    }
    return dot3(u1, u2);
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
    precise float rest = 1.0 - a;
    precise float r = square_root(rest) * p;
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
    precise vec3 s = divide3(t, scale);
    precise vec3 projected = s - n * dot3(n, s);
    precise float threshold = dot3(s, s) * VANISHING;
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
