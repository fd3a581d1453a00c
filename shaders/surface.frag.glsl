#version 330 core
// Two-sided Phong shading of the surface with the surface's own light and terms
// (frame_scene.h SurfaceStyle).

in vec3 viewPosition;
in vec3 viewNormal;

uniform vec3 surfaceColor;
uniform vec4 phongTerms;   // ambient, diffuse, specular, shininess
uniform vec3 towardLight;  // view space, unit
uniform vec3 lightColor;

out vec4 fragmentColor;

void main() {
  vec3 normal = normalize(viewNormal);
  vec3 towardEye = normalize(-viewPosition);
  // Two-sided: open meshes and faces seen from behind are lit as if they faced the camera.
  if (dot(normal, towardEye) < 0.0) normal = -normal;
  float diffuse = max(dot(normal, towardLight), 0.0);
  float specular = 0.0;
  if (diffuse > 0.0)
    specular = pow(max(dot(reflect(-towardLight, normal), towardEye), 0.0), phongTerms.w);
  vec3 color = surfaceColor * (phongTerms.x + phongTerms.y * diffuse) + phongTerms.z * specular;
  fragmentColor = vec4(lightColor * color, 1.0);
}
