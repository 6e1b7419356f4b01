#version 460
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

// Adjacency 5/5 and unit normals, one invocation per vertex: sorts the vertex's corners
// ascending (the order mesh::Adjacency gives), then normalises its normal. Rows of up to
// SHORT_ROW corners (nearly all) take an insertion sort, which reads each corner about once when
// the scatter left the row nearly in order; longer rows a heapsort, whose cost has no bad case.
// The corners are distinct, so both give the same row.
// It also reports the first vertex with a non-finite position, uv or normal (the input check).
// CPU twin: lengyel::unit_normal. With which = 2 it only sorts the welded vertex's row.

uint rows() { return params.which == 2u ? WELDED_CORNERS() : CORNERS(); }

uint corner_at(uint start, uint i) { return face_scratch_read(rows() + start + i); }

void swap_corners(uint start, uint i, uint j) {
    uint a = corner_at(start, i);
    face_scratch_write(rows() + start + i, corner_at(start, j));
    face_scratch_write(rows() + start + j, a);
}

void sift_down(uint start, uint root, uint n) {
    while (true) {
        uint child = 2u * root + 1u;
        if (child >= n) {
            return;
        }
        if (child + 1u < n && corner_at(start, child) < corner_at(start, child + 1u)) {
            child += 1u;
        }
        if (corner_at(start, root) >= corner_at(start, child)) {
            return;
        }
        swap_corners(start, root, child);
        root = child;
    }
}

#define SHORT_ROW 32u

void insertion_sort(uint start, uint n) {
    for (uint i = 1u; i < n; i++) {
        uint corner = corner_at(start, i);
        uint j = i;
        while (j > 0u) {
            uint before = corner_at(start, j - 1u);
            if (before < corner) {
                break;
            }
            face_scratch_write(rows() + start + j, before);
            j -= 1u;
        }
        if (j != i) {
            face_scratch_write(rows() + start + j, corner);
        }
    }
}

void heapsort(uint start, uint n) {
    for (uint s = n / 2u; s > 0u; s--) {
        sift_down(start, s - 1u, n);
    }
    for (uint end = n; end > 1u; end--) {
        swap_corners(start, 0u, end - 1u);
        sift_down(start, 0u, end - 1u);
    }
}

void main() {
    uint item = gl_GlobalInvocationID.x;
    if (item >= params.count) {
        return;
    }
    uint v = params.base + item;
    uint offsets = params.which == 2u ? WELD_OFFSETS() : OFFSETS();
    uint start = vertex_scratch_read(offsets + v);
    uint n = vertex_scratch_read(offsets + v + 1u) - start;
    if (n <= SHORT_ROW) {
        insertion_sort(start, n);
    } else {
        heapsort(start, n);
    }
    if (params.which == 2u) {
        return;
    }
    // The input check of the vertex (scan_totals copies the reports into the info header).
    if (!finite_vector(stored_position(v))) {
        vertex_scratch_max(PROBLEMS() + 1u, ~v);
    }
    if (!finite_vector(vec3(stored_uv(v), 0.0))) {
        vertex_scratch_max(PROBLEMS() + 2u, ~v);
    }
    if (!finite_vector(stored_normal(v))) {
        vertex_scratch_max(PROBLEMS() + 3u, ~v);
    }

    vec3 result;
    if (!normalized(input_normal(v), result)) {
        precise vec3 sum = vec3(0.0);
        for (uint i = 0u; i < n; i++) {
            uint face = corner_at(start, i) / 3u;
            vec3 p0 = vertex_position(corner_vertex(3u * face));
            vec3 p1 = vertex_position(corner_vertex(3u * face + 1u));
            vec3 p2 = vertex_position(corner_vertex(3u * face + 2u));
            precise vec3 e1 = p1 - p0;
            precise vec3 e2 = p2 - p0;
            sum += cross3(e1, e2);
        }
        if (!normalized(sum, result)) {
            result = vec3(0.0, 0.0, 1.0);
        }
    }
    write_vec(VERTEX_SCRATCH, NORMALS() + 3u * v, vec4(result, 0.0), 3u);
}
