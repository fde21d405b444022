#version 330
// A lit surface (tongue, palate, jaw). Positions in mm; u_model places the mesh in the world
// (identity, or the jaw's rigid transform), u_view_projection maps the world to the clip space.
uniform mat4 u_model;
uniform mat4 u_view_projection;
uniform vec4 u_clip_plane;  // keep points with dot(plane, (p, 1)) >= 0 (the cut-away)

in vec3 in_position;
in vec3 in_normal;
in vec4 in_colour;

out vec3 v_world;
out vec3 v_normal;
out vec4 v_colour;

void main() {
    vec4 world = u_model * vec4(in_position, 1.0);
    v_world = world.xyz;
    v_normal = mat3(u_model) * in_normal;   // the model matrix is a rotation plus a translation
    v_colour = in_colour;
    gl_Position = u_view_projection * world;
    // clipped before rasterisation, so the cut-away half costs nothing to shade
    gl_ClipDistance[0] = dot(u_clip_plane, world);
}
