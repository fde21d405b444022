#version 330
// An electrode disc: dull metal when open, bright warm yellow with a hot centre in contact.
uniform vec3 u_off_colour;
uniform vec3 u_on_colour;

in vec2 v_corner;
in float v_lit;

out vec4 f_colour;

void main() {
    float r = length(v_corner);
    vec3 off = u_off_colour * (1.15 - 0.45 * r);
    vec3 on = mix(vec3(1.0, 1.0, 0.9), u_on_colour, smoothstep(0.0, 0.8, r));
    vec3 colour = mix(off, on, v_lit);
    float edge = smoothstep(0.78, 1.0, r);
    f_colour = vec4(mix(colour, colour * 0.35, edge), 1.0);
}
