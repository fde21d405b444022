#version 330
// One segment (points 1 -> 2, with their neighbours 0 and 3) of a polyline as a band u_width
// pixels wide, mitred against the neighbouring segments so consecutive bands meet without gaps.
// With u_fringe > 0 the band is u_fringe pixels wider on each side and carries the distance
// across it (v_across, pixels from the centre line) for outline.frag's coverage ramp.
layout(lines_adjacency) in;
layout(triangle_strip, max_vertices = 4) out;

uniform vec2 u_viewport;   // picture size in pixels
uniform float u_width;     // band width in pixels
uniform float u_fringe;    // pixels added on each side for the antialiasing ramp (0: none)

out float v_across;

vec2 to_pixels(vec4 p) { return p.xy * 0.5 * u_viewport; }
vec4 to_clip(vec2 p) { return vec4(p / (0.5 * u_viewport), 0.0, 1.0); }

vec2 direction(vec2 a, vec2 b, vec2 fallback) {
    vec2 d = b - a;
    float n = length(d);
    return n > 1e-4 ? d / n : fallback;
}

vec2 miter(vec2 before, vec2 after, vec2 normal, float half_width) {
    // the offset at a joint: along the bisector, long enough to keep the band's width
    vec2 sum = before + after;
    vec2 m = length(sum) > 1e-4 ? normalize(vec2(-sum.y, sum.x)) : normal;
    return m * (half_width / max(dot(m, normal), 0.35));
}

void main() {
    vec2 p0 = to_pixels(gl_in[0].gl_Position), p1 = to_pixels(gl_in[1].gl_Position);
    vec2 p2 = to_pixels(gl_in[2].gl_Position), p3 = to_pixels(gl_in[3].gl_Position);
    vec2 d1 = direction(p1, p2, vec2(1.0, 0.0));
    vec2 n1 = vec2(-d1.y, d1.x);
    float half_width = 0.5 * u_width + u_fringe;
    vec2 m1 = miter(direction(p0, p1, d1), d1, n1, half_width);
    vec2 m2 = miter(d1, direction(p2, p3, d1), n1, half_width);
    gl_Position = to_clip(p1 + m1); v_across = half_width; EmitVertex();
    gl_Position = to_clip(p1 - m1); v_across = -half_width; EmitVertex();
    gl_Position = to_clip(p2 + m2); v_across = half_width; EmitVertex();
    gl_Position = to_clip(p2 - m2); v_across = -half_width; EmitVertex();
    EndPrimitive();
}
