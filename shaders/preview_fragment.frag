#version 460
// The preview's fragment stage, one view per mode: 0 lit with the normal map (each primitive's
// own, from its rectangle of the shared map image, or a procedural bump pattern in tangent
// space, so wrong tangents show as wrong lighting),
// 1 tangent xyz as colour, 2 w as colour (blue +1, orange -1), 3 split vertices (yellow) and
// fallback tangents (magenta) over grey.

layout(location = 0) in vec3 normal;
layout(location = 1) in vec4 tangent;
layout(location = 2) in vec2 uv;
layout(location = 3) in vec2 marker;
layout(location = 4) in vec2 map_uv;
layout(location = 5) flat in vec4 map_region;
layout(location = 6) flat in float map_scale;

layout(push_constant) uniform Push {
    mat4 view_projection;
    vec4 light;
    uvec4 mode;
} push;

layout(set = 0, binding = 0) uniform sampler2D normal_map;

layout(location = 0) out vec4 colour;

// The tangent-space normal of a bump pattern: h = 0.5 sin(2 pi 8 u) sin(2 pi 8 v).
vec3 procedural_normal(vec2 st) {
    float k = 6.2831853 * 8.0;
    float du = 0.5 * k * cos(k * st.x) * sin(k * st.y);
    float dv = 0.5 * k * sin(k * st.x) * cos(k * st.y);
    return normalize(vec3(-0.08 * du, -0.08 * dv, 1.0));
}

float lambert(vec3 n) {
    return 0.15 + 0.85 * max(dot(n, normalize(push.light.xyz)), 0.0);
}

void main() {
    vec3 n = normalize(normal);
    vec3 t = tangent.xyz - n * dot(n, tangent.xyz);
    t = dot(t, t) > 0.0 ? normalize(t) : vec3(1.0, 0.0, 0.0);
    float w = tangent.w < 0.0 ? -1.0 : 1.0;
    vec3 b = cross(n, t) * w;
    uint mode = push.mode.x;
    if (mode == 0u) {
        vec3 local;
        if (map_region.z > 0.0) {
            // The map repeats over its rectangle, kept half a texel inside it.
            vec2 half_texel = 0.5 / vec2(textureSize(normal_map, 0));
            vec2 inside = clamp(fract(map_uv), half_texel / map_region.zw,
                                1.0 - half_texel / map_region.zw);
            local = texture(normal_map, map_region.xy + inside * map_region.zw).xyz * 2.0 - 1.0;
            local.xy *= map_scale;
            local = dot(local, local) > 0.0 ? normalize(local) : vec3(0.0, 0.0, 1.0);
        } else {
            local = procedural_normal(uv);
        }
        vec3 shaded = normalize(t * local.x + b * local.y + n * local.z);
        colour = vec4(vec3(0.9, 0.85, 0.75) * lambert(shaded), 1.0);
    } else if (mode == 1u) {
        colour = vec4(tangent.xyz * 0.5 + 0.5, 1.0);
    } else if (mode == 2u) {
        vec3 base = w > 0.0 ? vec3(0.25, 0.45, 1.0) : vec3(1.0, 0.5, 0.15);
        colour = vec4(base * lambert(n), 1.0);
    } else {
        vec3 base = vec3(0.55) * lambert(n);
        base = mix(base, vec3(1.0, 0.9, 0.1), clamp(marker.x * 2.0, 0.0, 1.0));
        base = mix(base, vec3(1.0, 0.1, 0.9), clamp(marker.y * 2.0, 0.0, 1.0));
        colour = vec4(base, 1.0);
    }
}
