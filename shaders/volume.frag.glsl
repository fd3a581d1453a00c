#version 330 core
// Direct volume rendering (runtime/gl/renderer.cpp): each pixel's ray marched front to back
// through the RGBA voxels (colour from the transfer function, alpha the stored opacity), from
// where it enters the volume's box to where it leaves it or meets what is already drawn
// there: the scene's depth (surface and particles). The result is premultiplied and blended
// over the frame, so the volume in front of a particle veils it and the volume behind it is
// hidden, which is the composition by depth.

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

  vec4 sum = vec4(0.0);
  for (float t = tEnter + 0.5 * stepLength; t < tLeave; t += stepLength) {
    vec4 voxel = texture(voxels, (eye + direction * t) * textureScale + textureOffset);
    float alpha = 1.0 - pow(1.0 - min(voxel.a, 0.9999), opacityExponent);
    sum.rgb += (1.0 - sum.a) * alpha * voxel.rgb;
    sum.a += (1.0 - sum.a) * alpha;
    if (sum.a > 0.99) break;
  }
  fragmentColor = sum;
}
