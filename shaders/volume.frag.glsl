#version 330 core
// Direct volume rendering (runtime/gl/renderer.cpp): each pixel's ray marched front to back
// through the RGBA voxels (colour from the transfer function, alpha the stored opacity), from
// where it enters the volume's box to where it leaves it or meets what is already drawn
// there: the scene's depth (surface and particles). The result is premultiplied and blended
// over the frame, so the volume in front of a particle veils it and the volume behind it is
// hidden, which is the composition by depth. Where the store's gradient is given (`normals`:
// the unit normal and the gradient's strength), each sample is lit two-sided, Blinn-Phong with
// the surface's terms and light, and blended with its unlit colour by that strength, so that
// boundaries read as shaded surfaces and homogeneous material keeps its transfer colour.

uniform sampler3D voxels;
uniform sampler2D sceneDepth;
uniform vec2 viewportSize;
uniform vec2 viewRayScale;   // 1 / P[0][0], 1 / P[1][1]: the view-space ray through NDC (x, y)
uniform vec2 depthFromNdc;   // P[2][2], P[3][2]: view z = -depthFromNdc.y / (ndc z + depthFromNdc.x)
uniform mat3 worldFromViewRotation;
uniform vec3 eye;            // world space
uniform vec3 boxMin, boxMax;  // the voxels' domain, world space
uniform vec3 textureScale, textureOffset;  // texture coordinate = world * scale + offset
uniform float stepLength;    // world units
uniform float opacityExponent;  // stepLength / voxel spacing * opacity scale
uniform sampler3D normals;   // rgb: (n + 1) / 2, a: shading weight
uniform bool shaded;
uniform vec4 phongTerms;     // ambient, diffuse, specular, shininess
uniform vec3 towardLightView;  // view space, unit
uniform vec3 lightColor;

out vec4 fragmentColor;

void main() {
  vec2 ndc = gl_FragCoord.xy / viewportSize * 2.0 - 1.0;
  vec3 rayView = vec3(ndc * viewRayScale, -1.0);
  vec3 ray = worldFromViewRotation * rayView;  // world, reaching view depth 1 at parameter 1
  float rayLength = length(ray);
  vec3 direction = ray / rayLength;

  float depth = texelFetch(sceneDepth, ivec2(gl_FragCoord.xy), 0).r;
  float tScene = 1e30;
  if (depth < 1.0) {
    float viewZ = -depthFromNdc.y / (depth * 2.0 - 1.0 + depthFromNdc.x);
    tScene = -viewZ * rayLength;
  }
  vec3 inverse = 1.0 / direction;
  vec3 t0 = (boxMin - eye) * inverse, t1 = (boxMax - eye) * inverse;
  vec3 near = min(t0, t1), far = max(t0, t1);
  float tEnter = max(max(max(near.x, near.y), near.z), 0.0);
  float tLeave = min(min(min(far.x, far.y), far.z), tScene);
  if (tLeave <= tEnter) discard;

  vec3 towardLight = normalize(worldFromViewRotation * towardLightView);
  vec3 halfway = normalize(towardLight - direction);
  vec4 sum = vec4(0.0);
  for (float t = tEnter + 0.5 * stepLength; t < tLeave; t += stepLength) {
    vec3 at = (eye + direction * t) * textureScale + textureOffset;
    vec4 voxel = texture(voxels, at);
    float alpha = 1.0 - pow(1.0 - min(voxel.a, 0.9999), opacityExponent);
    if (alpha <= 0.0) continue;
    vec3 color = voxel.rgb;
    if (shaded) {
      vec4 encoded = texture(normals, at);
      vec3 normal = encoded.rgb * 2.0 - 1.0;
      float strength = encoded.a;
      if (strength > 0.0 && dot(normal, normal) > 1e-4) {
        normal = normalize(normal);
        if (dot(normal, direction) > 0.0) normal = -normal;  // two-sided: face the eye
        float diffuse = max(dot(normal, towardLight), 0.0);
        float specular = diffuse > 0.0 ? pow(max(dot(normal, halfway), 0.0), phongTerms.w) : 0.0;
        vec3 lit = lightColor * (color * (phongTerms.x + phongTerms.y * diffuse) +
                                 phongTerms.z * specular);
        color = mix(color, lit, strength);
      }
    }
    sum.rgb += (1.0 - sum.a) * alpha * color;
    sum.a += (1.0 - sum.a) * alpha;
    if (sum.a > 0.99) break;
  }
  fragmentColor = sum;
}
