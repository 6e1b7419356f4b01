#version 460
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

// Adjacency 5/5 and unit normals, one invocation per vertex: heapsorts the vertex's corners
// ascending (the order mesh::Adjacency gives), then normalises its normal.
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

void main() {
    uint item = gl_GlobalInvocationID.x;
    if (item >= params.count) {
        return;
    }
    uint v = params.base + item;
    uint offsets = params.which == 2u ? WELD_OFFSETS() : OFFSETS();
    uint start = vertex_scratch_read(offsets + v);
    uint n = vertex_scratch_read(offsets + v + 1u) - start;
    for (uint s = n / 2u; s > 0u; s--) {
        sift_down(start, s - 1u, n);
    }
    for (uint end = n; end > 1u; end--) {
        swap_corners(start, 0u, end - 1u);
        sift_down(start, 0u, end - 1u);
    }
    if (params.which == 2u) {
        return;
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
    write_vec(4u, NORMALS() + 3u * v, vec4(result, 0.0), 3u);
}
