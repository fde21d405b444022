#version 330
// The outline's colour; with a fringe (u_fringe > 0, blending on) its coverage of the pixel: a
// one-pixel ramp at each side of the band, as a box filter of the band gives.
uniform vec3 u_colour;
uniform float u_width;
uniform float u_fringe;
in float v_across;
out vec4 f_colour;

void main() {
    float coverage = u_fringe > 0.0 ? clamp(0.5 * u_width + 0.5 - abs(v_across), 0.0, 1.0) : 1.0;
    f_colour = vec4(u_colour, coverage);
}
