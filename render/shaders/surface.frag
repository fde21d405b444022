#version 330
// Illustration-style shading: a hemisphere ambient, a key and a fill light (Blinn-Phong), a soft
// rim that outlines translucent surfaces, and a flat section colour where a cut-away plane opens
// the mesh (back faces seen through the cut).
uniform vec3 u_eye;             // camera position, mm
uniform vec3 u_key_direction;   // towards the key light, unit
uniform vec3 u_fill_direction;  // towards the fill light, unit
uniform float u_alpha;          // base opacity
uniform float u_rim;            // how much the silhouette rim adds to opacity and brightness
uniform vec3 u_rim_colour;      // light on dark backgrounds, dark on light ones
uniform float u_specular;       // specular strength
uniform float u_shininess;
uniform vec3 u_section_colour;  // colour of the cut surface (back faces)
uniform bool u_section;         // back faces show the section colour (opaque cut meshes)

in vec3 v_world;
in vec3 v_normal;
in vec4 v_colour;

out vec4 f_colour;

void main() {
    vec3 view = normalize(u_eye - v_world);
    vec3 normal = normalize(v_normal);
    if (!gl_FrontFacing) {
        if (u_section) {
            // Inside of a cut mesh: flat, slightly darker towards the far side for depth.
            float depth_shade = 0.75 + 0.25 * abs(dot(normal, view));
            f_colour = vec4(u_section_colour * depth_shade, 1.0);
            return;
        }
        normal = -normal;
    }
    float up = 0.5 + 0.5 * normal.z;
    vec3 ambient = mix(vec3(0.24, 0.22, 0.25), vec3(0.36, 0.36, 0.40), up);
    // warm key from above and in front, cool fill from below on the other side
    float key = max(dot(normal, u_key_direction), 0.0);
    float fill = max(dot(normal, u_fill_direction), 0.0);
    vec3 half_vector = normalize(u_key_direction + view);
    float highlight = pow(max(dot(normal, half_vector), 0.0), u_shininess) * step(0.0, key);
    float facing = abs(dot(normal, view));
    float rim = (1.0 - facing) * (1.0 - facing);
    vec3 light = ambient + vec3(0.84, 0.78, 0.70) * key + vec3(0.22, 0.26, 0.34) * fill;
    vec3 colour = v_colour.rgb * light + u_specular * highlight * vec3(1.0, 0.97, 0.92);
    // rim light: a pale edge along the silhouette, stronger where the key light grazes from above
    colour += u_rim * rim * (0.30 + 0.25 * up) * u_rim_colour;
    float base_alpha = u_alpha * v_colour.a;
    float alpha = clamp(base_alpha + u_rim * rim * (1.0 - base_alpha), 0.0, 1.0);
    f_colour = vec4(colour, alpha);
}
