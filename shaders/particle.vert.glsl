#version 330 core
// Particle heads as GL_POINTS (shapes kPoints and kComets): one vertex per particle, sized by
// gl_PointSize and lit once per particle with the particles' own light (Lum et al. 2002, §3.5).

layout(location = 0) in vec3 position;  // world space
layout(location = 1) in vec3 normal;    // world space surface normal; zero means unlit
layout(location = 2) in vec4 color;
layout(location = 3) in float radius;   // world radius, read when sizeMode == 2

uniform mat4 viewFromWorld;
uniform mat3 viewNormalFromWorld;
uniform mat4 clipFromView;
uniform float viewportHeight;  // pixels
uniform int sizeMode;          // 0 constant pixels, 1 uniform world radius, 2 per-particle radius
uniform float pixelDiameter;
uniform float worldRadius;
uniform float depthOffsetRadii;
uniform vec4 phongTerms;   // ambient, diffuse, specular, shininess
uniform vec3 towardLight;  // view space, unit
uniform vec3 lightColor;

out vec4 litColor;
out float diameterPixels;

void main() {
  vec4 view = viewFromWorld * vec4(position, 1.0);
  // Pixels per view-space unit at this depth: projection scale times half the viewport over w.
  float w = max(-view.z, 1e-6);
  float pixelsPerUnit = clipFromView[1][1] * viewportHeight * 0.5 / w;
  float diameter = sizeMode == 0 ? pixelDiameter
                                 : 2.0 * (sizeMode == 1 ? worldRadius : radius) * pixelsPerUnit;
  diameterPixels = max(diameter, 1.0);
  gl_PointSize = diameterPixels;

  // Along the eye ray, so the disc keeps its place on screen while it moves in front of the
  // surface it lies on.
  float viewRadius = 0.5 * diameterPixels / pixelsPerUnit;
  vec3 towardEye = normalize(-view.xyz);
  gl_Position = clipFromView * vec4(view.xyz + towardEye * viewRadius * depthOffsetRadii, 1.0);

  vec3 rgb = color.rgb;
  if (dot(normal, normal) > 0.25) {
    vec3 n = normalize(viewNormalFromWorld * normal);
    if (dot(n, towardEye) < 0.0) n = -n;
    float diffuse = max(dot(n, towardLight), 0.0);
    float specular = 0.0;
    if (diffuse > 0.0)
      specular = pow(max(dot(reflect(-towardLight, n), towardEye), 0.0), phongTerms.w);
    rgb = lightColor * (color.rgb * (phongTerms.x + phongTerms.y * diffuse) +
                        phongTerms.z * specular);
  }
  litColor = vec4(rgb, color.a);
}
