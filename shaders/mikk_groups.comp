#version 460
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"
#include "mikk_common.glsl"

// Groups, one invocation per welded vertex (empty rows return at once): union-find over the
// faces around the vertex (edge neighbours of equal orientation), a linked list of each group's
// members in row order, then each group's angle-weighted sum of projected face tangents, with
// MikkTSpace's sub-groups when two members point opposite (mikk_common's `opposite`), written to every member
// corner. Degenerate faces' corners copy the first ordinary corner's tangent and take their
// face's w. Fixed order throughout, no
// atomics. CPU twin: mikktspace::vertex_groups.

uint row_start;

uint slot_corner(uint s) { return welded_adjacent(row_start + s); }
uint parent(uint s) { return face_scratch_read(ROOT() + row_start + s); }
void set_parent(uint s, uint p) { face_scratch_write(ROOT() + row_start + s, p); }
uint next_member(uint s) { return face_scratch_read(NEXT() + row_start + s); }
bool slot_degenerate(uint s) { return (face_flags(slot_corner(s) / 3u) & DEGENERATE) != 0u; }
bool slot_ordinary(uint s) { return (face_flags(slot_corner(s) / 3u) & GROUP_WITH_ANY) == 0u; }
// A corner's sub-group while its group is summed: words 1 and 2 of its frame.
uvec2 sub_group_of(uint c) {
    return uvec2(face_scratch_read(FRAMES() + 4u * c + 1u), face_scratch_read(FRAMES() + 4u * c + 2u));
}
// The group's first member, kept in the root corner's first frame word until it is written.
uint head(uint r) { return face_scratch_read(FRAMES() + 4u * slot_corner(r)); }
void set_head(uint r, uint s) { face_scratch_write(FRAMES() + 4u * slot_corner(r), s); }

// The w bit of every corner of degenerate face f: the orientation of the first ordinary face
// (in row order) at the welded vertex of its first corner that has one, then its second, then
// its third; 0 (w = +1) when none has. CPU twin: mikktspace::groups::degenerate_face_w.
uint degenerate_face_w(uint f) {
    for (uint k = 0u; k < 3u; k++) {
        uint u = welded_corner(3u * f + k);
        uint end = welded_offset(u + 1u);
        for (uint slot = welded_offset(u); slot < end; slot++) {
            uint g = welded_adjacent(slot) / 3u;
            if ((face_flags(g) & DEGENERATE) == 0u) {
                return face_preserving(g) ? 0u : W_NEGATIVE;
            }
        }
    }
    return 0u;
}

// Path halving, as the CPU's `find`.
uint find(uint s) {
    while (parent(s) != s) {
        uint up = parent(parent(s));
        set_parent(s, up);
        s = up;
    }
    return s;
}

// The position of corner c in the (ascending) row of n slots.
uint slot_of(uint c, uint n) {
    uint low = 0u;
    uint high = n;
    while (low < high) {
        uint middle = (low + high) / 2u;
        if (slot_corner(middle) < c) {
            low = middle + 1u;
        } else {
            high = middle;
        }
    }
    return low;
}

// The steady directions of slot s's face's tangent and bitangent (the simple-group test's).
void slot_directions(uint s, vec3 n, out vec3 tangent, out vec3 bitangent) {
    uint c = slot_corner(s);
    vec3 os;
    vec3 ot;
    face_vectors(c / 3u, os, ot);
    tangent = steady_direction(n, os);
    bitangent = steady_direction(n, ot);
}

// mikktspace::Topology::exact_directions: the exact projections of slot s's face's signed
// tangent and bitangent on the plane of the weld normal.
void exact_directions(uint s, vec3 weld_n, out vec3 tangent, out vec3 bitangent) {
    vec3 os;
    vec3 ot;
    signed_face_vectors(load_face(slot_corner(s) / 3u), os, ot);
    tangent = exact_projection(weld_n, os);
    bitangent = exact_projection(weld_n, ot);
}

// slot_directions and the slot's angle-weighted contribution.
void slot_vectors(uint s, vec3 n, out vec3 tangent, out vec3 bitangent, out vec4 contribution) {
    uint c = slot_corner(s);
    Face face = load_face(c / 3u);
    vec3 os;
    vec3 ot;
    face_vectors_of(face, os, ot);
    tangent = steady_direction(n, os);
    bitangent = steady_direction(n, ot);
    contribution = corner_contribution(os, n, face, c % 3u);
}

void main() {
    uint item = gl_GlobalInvocationID.x;
    if (item >= params.count) {
        return;
    }
    uint w = params.base + item;
    row_start = welded_offset(w);
    uint n_slots = welded_offset(w + 1u) - row_start;
    if (n_slots == 0u) {
        return;
    }
    vec3 n = unit_normal(w);
    for (uint s = 0u; s < n_slots; s++) {
        set_parent(s, s);
    }
    for (uint s = 0u; s < n_slots; s++) {
        uint c = slot_corner(s);
        uint f = c / 3u;
        if ((face_flags(f) & DEGENERATE) != 0u) {
            continue;
        }
        uint next = neighbor(f, c % 3u);
        if (next == NO_NEIGHBOR || face_preserving(next) != face_preserving(f)) {
            continue;
        }
        uint t = slot_of(3u * next + corner_at(next, w), n_slots);
        uint a = find(s);
        uint b = find(t);
        set_parent(max(a, b), min(a, b));
    }
    // The common vertex (mikktspace::groups_of's shortcut): every face ordinary, one group (all
    // slots found at slot 0), and the group simple. Its frames are those of the general path
    // below (the same sums in the same order, the word of slot 0), found without the member
    // lists. A group that is not simple goes on to the general path.
    bool one_group = true;
    for (uint s = 0u; s < n_slots; s++) {
        if (!slot_ordinary(s) || find(s) != 0u) {
            one_group = false;
        }
    }
    if (one_group) {
        precise vec3 sum_tangent = vec3(0.0);
        precise vec3 sum_bitangent = vec3(0.0);
        precise vec4 sum = vec4(0.0);
        for (uint s = 0u; s < n_slots; s++) {
            vec3 t;
            vec3 b;
            vec4 contribution;
            slot_vectors(s, n, t, b, contribution);
            sum_tangent += t;
            sum_bitangent += b;
            sum += contribution;
        }
        bool simple = true;
        precise float limit_t = SIMPLE_MARGIN * max_abs3(sum_tangent);
        precise float limit_b = SIMPLE_MARGIN * max_abs3(sum_bitangent);
        for (uint s = 0u; n_slots <= EXACT_LIMIT && s < n_slots; s++) {
            vec3 t;
            vec3 b;
            slot_directions(s, n, t, b);
            if (!(dot3(t, sum_tangent) > limit_t && dot3(b, sum_bitangent) > limit_b)) {
                simple = false;
            }
        }
        if (simple) {
            vec3 tangent;
            uint fallback = 0u;
            if (!final_tangent(n, sum, tangent)) {
                tangent = fallback_tangent(n);
                fallback = FALLBACK;
            }
            for (uint s = 0u; s < n_slots; s++) {
                uint c = slot_corner(s);
                uint bits = (face_preserving(c / 3u) ? 0u : W_NEGATIVE) | fallback;
                write_frame(c, tangent, row_start | bits);
            }
            return;
        }
    }
    // Roots for every slot, empty member lists, then the lists in ascending order.
    for (uint s = 0u; s < n_slots; s++) {
        uint r = find(s);
        set_parent(s, r);
        if (r == s && !slot_degenerate(s)) {
            set_head(s, NO_NEIGHBOR);
        }
    }
    for (uint i = n_slots; i > 0u; i--) {
        uint s = i - 1u;
        if (!slot_degenerate(s)) {
            uint r = parent(s);
            face_scratch_write(NEXT() + row_start + s, head(r));
            set_head(r, s);
        }
    }
    for (uint r = 0u; r < n_slots; r++) {
        if (parent(r) != r || slot_degenerate(r)) {
            continue;
        }
        uint first = head(r);
        precise vec3 sum_tangent = vec3(0.0);
        precise vec3 sum_bitangent = vec3(0.0);
        precise vec4 sum = vec4(0.0);
        uint members = 0u;
        for (uint m = first; m != NO_NEIGHBOR; m = next_member(m)) {
            members += 1u;
            if (slot_ordinary(m)) {
                vec3 t;
                vec3 b;
                vec4 contribution;
                slot_vectors(m, n, t, b, contribution);
                sum_tangent += t;
                sum_bitangent += b;
                sum += contribution;
            }
        }
        bool simple = true;
        for (uint m = first; members <= EXACT_LIMIT && m != NO_NEIGHBOR; m = next_member(m)) {
            if (slot_ordinary(m)) {
                vec3 t;
                vec3 b;
                slot_directions(m, n, t, b);
                precise float limit_t = SIMPLE_MARGIN * max_abs3(sum_tangent);
                precise float limit_b = SIMPLE_MARGIN * max_abs3(sum_bitangent);
                if (!(dot3(t, sum_tangent) > limit_t && dot3(b, sum_bitangent) > limit_b)) {
                    simple = false;
                }
            }
        }
        if (simple) {
            // Every member has the group's sum, so the same tangent, named by the first member.
            vec3 tangent;
            uint fallback = 0u;
            if (!final_tangent(n, sum, tangent)) {
                tangent = fallback_tangent(n);
                fallback = FALLBACK;
            }
            for (uint m = first; m != NO_NEIGHBOR; m = next_member(m)) {
                uint c = slot_corner(m);
                uint bits = (face_preserving(c / 3u) ? 0u : W_NEGATIVE) | fallback;
                write_frame(c, tangent, (row_start + first) | bits);
            }
            continue;
        }
        // Not simple: each corner's sub-group (MikkTSpace's), the ordinary members its sum takes,
        // one bit per member in group order (at most EXACT_LIMIT = 64: two words), kept in words
        // 1 and 2 of the corner's frame until its tangent is written; then the group word of
        // each corner (the first member with the same sub-group) in word 3; then the sums.
        vec3 weld_n = weld_normal(w);
        for (uint m = first; m != NO_NEIGHBOR; m = next_member(m)) {
            bool any = !slot_ordinary(m);
            vec3 tm = vec3(0.0);
            vec3 bm = vec3(0.0);
            if (!any) {
                exact_directions(m, weld_n, tm, bm);
            }
            uvec2 sub_group = uvec2(0u);
            uint bit = 0u;
            for (uint e = first; e != NO_NEIGHBOR; e = next_member(e), bit++) {
                if (!slot_ordinary(e)) {
                    continue;
                }
                bool member = any || e == m;
                if (!member) {
                    vec3 te;
                    vec3 be;
                    exact_directions(e, weld_n, te, be);
                    member = !(opposite(tm, te) || opposite(bm, be));
                }
                if (member) {
                    if (bit < 32u) {
                        sub_group.x |= 1u << bit;
                    } else {
                        sub_group.y |= 1u << (bit - 32u);
                    }
                }
            }
            uint c = slot_corner(m);
            face_scratch_write(FRAMES() + 4u * c + 1u, sub_group.x);
            face_scratch_write(FRAMES() + 4u * c + 2u, sub_group.y);
        }
        for (uint m = first; m != NO_NEIGHBOR; m = next_member(m)) {
            uint c = slot_corner(m);
            uvec2 sub_group = sub_group_of(c);
            uint id = row_start + m;
            for (uint e = first; e != m; e = next_member(e)) {
                if (sub_group_of(slot_corner(e)) == sub_group) {
                    id = row_start + e;
                    break;
                }
            }
            face_scratch_write(FRAMES() + 4u * c + 3u, id);
        }
        for (uint m = first; m != NO_NEIGHBOR; m = next_member(m)) {
            uint c = slot_corner(m);
            uvec2 sub_group = sub_group_of(c);
            uint id = corner_group(c);
            precise vec4 member_sum = vec4(0.0);
            uint bit = 0u;
            for (uint e = first; e != NO_NEIGHBOR; e = next_member(e), bit++) {
                uint word = bit < 32u ? sub_group.x : sub_group.y;
                if (((word >> (bit & 31u)) & 1u) != 0u) {
                    vec3 te;
                    vec3 be;
                    vec4 ce;
                    slot_vectors(e, n, te, be, ce);
                    member_sum += ce;
                }
            }
            uint bits = face_preserving(c / 3u) ? 0u : W_NEGATIVE;
            vec3 tangent;
            if (!final_tangent(n, member_sum, tangent)) {
                tangent = fallback_tangent(n);
                bits |= FALLBACK;
            }
            write_frame(c, tangent, id | bits);
        }
    }
    // Degenerate faces' corners: the first ordinary corner's tangent, else the fallback, in a
    // group of their own (GROUP_ID), with their face's w (degenerate_face_w).
    vec3 donor_tangent = fallback_tangent(n);
    uint donor_group = GROUP_ID | FALLBACK;
    for (uint s = 0u; s < n_slots; s++) {
        if (!slot_degenerate(s)) {
            vec4 frame = corner_frame(slot_corner(s));
            donor_tangent = frame.xyz;
            donor_group = GROUP_ID | (corner_group(slot_corner(s)) & FALLBACK);
            break;
        }
    }
    for (uint s = 0u; s < n_slots; s++) {
        if (slot_degenerate(s)) {
            uint c = slot_corner(s);
            write_frame(c, donor_tangent, donor_group | degenerate_face_w(c / 3u));
        }
    }
}
