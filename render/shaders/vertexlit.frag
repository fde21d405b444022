#version 330
// The colour lit at the vertices (vertexlit.vert), interpolated.
in vec4 v_colour;

out vec4 f_colour;

void main() {
    f_colour = v_colour;
}
