#version 330
// The antialiased rim of a fill's edge that no outline covers: the edge (points 1 -> 2 of a
// triangle whose third corner is point 0) widened outwards, away from the triangle, by u_fringe
// pixels; v_out is the distance outside the edge (pixels) for fringe.frag's coverage ramp.
layout(lines_adjacency) in;
layout(triangle_strip, max_vertices = 4) out;

uniform vec2 u_viewport;
uniform float u_fringe;

out float v_out;

vec2 to_pixels(vec4 p) { return p.xy * 0.5 * u_viewport; }
vec4 to_clip(vec2 p) { return vec4(p / (0.5 * u_viewport), 0.0, 1.0); }

void main() {
    vec2 c = to_pixels(gl_in[0].gl_Position);
    vec2 a = to_pixels(gl_in[1].gl_Position), b = to_pixels(gl_in[2].gl_Position);
    vec2 d = b - a;
    float n = length(d);
    if (n < 1e-4) return;
    d /= n;
    vec2 normal = vec2(-d.y, d.x);
    if (dot(normal, c - a) > 0.0) normal = -normal;   // outwards: away from the triangle
    // a little past the ends, so that the rims of neighbouring edges leave no notch at a corner
    vec2 a0 = a - d * 0.5, b0 = b + d * 0.5;
    gl_Position = to_clip(a0); v_out = 0.0; EmitVertex();
    gl_Position = to_clip(b0); v_out = 0.0; EmitVertex();
    gl_Position = to_clip(a0 + normal * u_fringe); v_out = u_fringe; EmitVertex();
    gl_Position = to_clip(b0 + normal * u_fringe); v_out = u_fringe; EmitVertex();
    EndPrimitive();
}
