#version 460
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"
#include "mikk_common.glsl"

// Faces, one invocation per face: the face flags (degenerate, orientation preserving, group
// with any) and the count of faces without a tangent of their own. CPU twin:
// mikktspace::face_info (the vectors are recomputed where they are needed).
void main() {
    uint item = gl_GlobalInvocationID.x;
    if (item >= params.count) {
        return;
    }
    uint f = params.base + item;
    vec3 os;
    vec3 ot;
    uint flags = face_vectors(f, os, ot);
    face_scratch_write(FLAGS() + f, flags);
    if ((flags & (GROUP_WITH_ANY | DEGENERATE)) != 0u) {
        info_out_add(params.info_offset + INFO_DEGENERATE, 1u);
    }
}
