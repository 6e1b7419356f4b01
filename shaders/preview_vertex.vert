#version 460
// The preview's vertex stage: positions through the camera, the rest to the fragment stage.
// Rust twin: `gpu::preview::Vertex` and `gpu::preview::Push`.

layout(location = 0) in vec3 position;
layout(location = 1) in vec3 normal;
layout(location = 2) in vec4 tangent;
layout(location = 3) in vec2 uv;
layout(location = 4) in vec2 marker;
layout(location = 5) in vec2 map_uv;
layout(location = 6) in vec4 map_region;
layout(location = 7) in vec2 map_scale;

layout(push_constant) uniform Push {
    mat4 view_projection;
    vec4 light;      // xyz: direction towards the light (world), w unused
    uvec4 mode;      // x: 0 shaded, 1 tangent colours, 2 w, 3 splits and fallbacks
} push;

layout(location = 0) out vec3 out_normal;
layout(location = 1) out vec4 out_tangent;
layout(location = 2) out vec2 out_uv;
layout(location = 3) out vec2 out_marker;
layout(location = 4) out vec2 out_map_uv;
layout(location = 5) flat out vec4 out_map_region;
layout(location = 6) flat out float out_map_scale;

void main() {
    gl_Position = push.view_projection * vec4(position, 1.0);
    out_normal = normal;
    out_tangent = tangent;
    out_uv = uv;
    out_marker = marker;
    out_map_uv = map_uv;
    out_map_region = map_region;
    out_map_scale = map_scale.x;
}
