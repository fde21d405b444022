#version 330
// A surface lit per vertex (Gouraud): the same illustration lighting as surface.frag, evaluated
// at the vertices so the fragment shader only passes a colour on. On llvmpipe, where shading is
// paid per pixel in software, this makes large flat or translucent surfaces several times cheaper;
// their meshes are fine enough that the highlights still read.
uniform mat4 u_model;
uniform mat4 u_view_projection;
uniform vec4 u_clip_plane;      // keep points with dot(plane, (p, 1)) >= 0 (the cut-away)
uniform vec3 u_eye;             // camera position, mm
uniform vec3 u_key_direction;   // towards the key light, unit
uniform vec3 u_fill_direction;  // towards the fill light, unit
uniform float u_alpha;          // base opacity
uniform float u_rim;            // how much the silhouette rim adds to opacity and brightness
uniform vec3 u_rim_colour;      // light on dark backgrounds, dark on light ones
uniform float u_specular;       // specular strength
uniform float u_shininess;
uniform vec3 u_section_colour;  // colour of the cut surface (back faces)
uniform bool u_section;         // the drawn (back) faces show the section colour
uniform float u_facing;         // +1: front faces are drawn, -1: back faces (normals turned round),
                                // 0: both (normals turned to the camera per vertex)

in vec3 in_position;
in vec3 in_normal;
in vec4 in_colour;

out vec4 v_colour;

void main() {
    vec4 world = u_model * vec4(in_position, 1.0);
    gl_Position = u_view_projection * world;
    gl_ClipDistance[0] = dot(u_clip_plane, world);
    vec3 view = normalize(u_eye - world.xyz);
    vec3 normal = normalize(mat3(u_model) * in_normal);
    if (u_section && u_facing < 0.0) {
        // Inside of a cut mesh: flat, slightly darker towards the far side for depth.
        float depth_shade = 0.75 + 0.25 * abs(dot(normal, view));
        v_colour = vec4(u_section_colour * depth_shade, 1.0);
        return;
    }
    // u_facing 0: both sides drawn, each vertex lit on the side that faces the camera
    normal *= u_facing != 0.0 ? u_facing : (dot(normal, view) >= 0.0 ? 1.0 : -1.0);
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
    vec3 colour = in_colour.rgb * light + u_specular * highlight * vec3(1.0, 0.97, 0.92);
    // rim light: a pale edge along the silhouette, stronger where the key light grazes from above
    colour += u_rim * rim * (0.30 + 0.25 * up) * u_rim_colour;
    float base_alpha = u_alpha * in_colour.a;
    float alpha = clamp(base_alpha + u_rim * rim * (1.0 - base_alpha), 0.0, 1.0);
    v_colour = vec4(colour, alpha);
}
