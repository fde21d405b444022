#version 330
// One EPG electrode per instance: a small disc facing the camera at the electrode's position.
uniform mat4 u_view_projection;
uniform vec3 u_right;      // camera right, unit (world)
uniform vec3 u_up;         // camera up, unit (world)
uniform vec3 u_toward_eye; // offset towards the camera so the disc sits on the palate surface
uniform float u_radius;    // mm

in vec2 in_corner;         // unit disc vertex
in vec3 in_centre;         // electrode position, mm (per instance)
in float in_lit;           // 1 in contact, 0 not (per instance)

out vec2 v_corner;
out float v_lit;

void main() {
    vec3 world = in_centre + u_toward_eye + u_radius * (in_corner.x * u_right + in_corner.y * u_up);
    v_corner = in_corner;
    v_lit = in_lit;
    gl_Position = u_view_projection * vec4(world, 1.0);
}
