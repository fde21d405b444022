#version 330
// A fill's colour over the pixels just outside its edge, with the part of each pixel the fill
// covers (pixel centres inside the edge are filled whole by the fill itself).
uniform vec3 u_colour;
in float v_out;
out vec4 f_colour;

void main() {
    f_colour = vec4(u_colour, clamp(0.5 - v_out, 0.0, 1.0));
}
