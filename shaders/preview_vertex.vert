#version 460
// The preview's vertex stage: positions through the camera, the rest to the fragment stage.
// Rust twin: `gpu::preview::Vertex` and `gpu::preview::Push`.

layout(location = 0) in vec3 position;
layout(location = 1) in vec3 normal;
layout(location = 2) in vec4 tangent;
layout(location = 3) in vec2 uv;
layout(location = 4) in vec2 marker;

layout(push_constant) uniform Push {
    mat4 view_projection;
    vec4 light;      // xyz: direction towards the light (world), w unused
    uvec4 mode;      // x: 0 shaded, 1 tangent colours, 2 w, 3 splits and fallbacks; y: 1 = normal map
} push;

layout(location = 0) out vec3 out_normal;
layout(location = 1) out vec4 out_tangent;
layout(location = 2) out vec2 out_uv;
layout(location = 3) out vec2 out_marker;

void main() {
    gl_Position = push.view_projection * vec4(position, 1.0);
    out_normal = normal;
    out_tangent = tangent;
    out_uv = uv;
    out_marker = marker;
}
