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
// Issue 15: windows of finer levels around where the view looks, stacked along z in one
// texture; a sample within a window's voxels is taken from the finest that holds it, and the
// march steps there by that window's spacing, with the opacity per length unchanged. Within
// windowBlend of a window's faces inside the volume the sample fades into the next coarser
// one's, so no seam shows where the level changes.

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
const int kMaxWindows = 6;   // VolumeTexture::kMaxWindows
uniform int windowCount;
uniform vec3 windowMin[kMaxWindows], windowMax[kMaxWindows];  // world, the voxels' centres
uniform vec3 windowScale[kMaxWindows], windowOffset[kMaxWindows];
uniform float windowStep[kMaxWindows], windowExponent[kMaxWindows];
// The faces a window blends across (those on the volume's own faces pushed out of reach).
uniform vec3 windowBlendMin[kMaxWindows], windowBlendMax[kMaxWindows];
uniform float windowBlend[kMaxWindows];  // world units
// Empty space: per block of kBlockVoxels³ cells of a window, the largest opacity its samples
// can take (stacked along z as the windows are, from block windowBlockZ); a march sample in an
// empty block moves on to where the ray leaves it.
const float kBlockVoxels = 8.0;  // Renderer's kOccupancyBlock
uniform vec3 windowSpacing[kMaxWindows];
uniform ivec3 windowBlocks[kMaxWindows];
uniform int windowBlockZ[kMaxWindows];
uniform sampler3D windowOccupancy;
uniform sampler3D windowVoxels;
uniform sampler3D windowNormals;
// The whole volume's empty space, as the windows': per block of its cells, from boxMin.
uniform vec3 wholeSpacing;
uniform ivec3 wholeBlocks;
uniform sampler3D wholeOccupancy;

out vec4 fragmentColor;

// The colour and opacity, and the encoded normal, at `world` in window `w` or in the whole
// volume (w < 0); branches rather than selects, so that only the texture needed is read.
vec4 voxelAt(int w, vec3 world) {
  if (w < 0) return texture(voxels, world * textureScale + textureOffset);
  return texture(windowVoxels, world * windowScale[w] + windowOffset[w]);
}
vec4 normalAt(int w, vec3 world) {
  if (w < 0) return texture(normals, world * textureScale + textureOffset);
  return texture(windowNormals, world * windowScale[w] + windowOffset[w]);
}

// The block of kBlockVoxels³ cells that `world` lies in, of voxels from `origin` at `spacing`,
// clamped to [0, last]; and how far along the ray (1 / direction: `inverse`) `world` is from
// leaving it.
ivec3 blockAt(vec3 world, vec3 origin, vec3 spacing, ivec3 last) {
  vec3 cell = (world - origin) / spacing;
  return clamp(ivec3(floor(cell / kBlockVoxels)), ivec3(0), last);
}
float blockExit(vec3 world, vec3 origin, vec3 spacing, ivec3 block, vec3 inverse) {
  vec3 low = origin + vec3(block) * kBlockVoxels * spacing;
  vec3 high = low + kBlockVoxels * spacing;
  vec3 leave = max((low - world) * inverse, (high - world) * inverse);
  return max(min(min(leave.x, leave.y), leave.z), 0.0);
}

// The sample's colour lit with the store's gradient (`encoded`), two-sided.
vec3 shade(vec3 color, vec4 encoded, vec3 direction, vec3 towardLight, vec3 halfway) {
  vec3 normal = encoded.rgb * 2.0 - 1.0;
  float strength = encoded.a;
  if (strength > 0.0 && dot(normal, normal) > 1e-4) {
    normal = normalize(normal);
    if (dot(normal, direction) > 0.0) normal = -normal;  // two-sided: face the eye
    float diffuse = max(dot(normal, towardLight), 0.0);
    float specular = diffuse > 0.0 ? pow(max(dot(normal, halfway), 0.0), phongTerms.w) : 0.0;
    vec3 lit =
        lightColor * (color * (phongTerms.x + phongTerms.y * diffuse) + phongTerms.z * specular);
    color = mix(color, lit, strength);
  }
  return color;
}

// The whole volume's samples from t on while before `end`, at its step, composited front to
// back into `sum`; where it stopped. A sample in an empty block moves on to the first sample
// past where the ray leaves the block: the samples stay where a march taking each would take
// them (landing on the block's face instead would line up every ray's samples on the faces,
// which shows as stripes).
float marchWhole(float t, float end, vec3 direction, vec3 inverse, vec3 towardLight,
                 vec3 halfway, inout vec4 sum) {
  ivec3 lastBlock = wholeBlocks - 1;
  float next = t;
  for (; t < end; t = next) {
    next = t + stepLength;
    vec3 world = eye + direction * t;
    ivec3 block = blockAt(world, boxMin, wholeSpacing, lastBlock);
    if (texelFetch(wholeOccupancy, block, 0).r == 0.0) {
      float skipped = blockExit(world, boxMin, wholeSpacing, block, inverse);
      next = t + max(ceil(skipped / stepLength), 1.0) * stepLength;
      continue;
    }
    vec3 at = world * textureScale + textureOffset;
    vec4 voxel = texture(voxels, at);
    float alpha = 1.0 - pow(1.0 - min(voxel.a, 0.9999), opacityExponent);
    if (alpha <= 0.0) continue;
    vec3 color = voxel.rgb;
    if (shaded) color = shade(color, texture(normals, at), direction, towardLight, halfway);
    sum.rgb += (1.0 - sum.a) * alpha * color;
    sum.a += (1.0 - sum.a) * alpha;
    if (sum.a > 0.99) break;
  }
  return t;
}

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
  if (windowCount == 0) {
    // The whole volume alone.
    marchWhole(tEnter + 0.5 * stepLength, tLeave, direction, inverse, towardLight, halfway, sum);
    fragmentColor = sum;
    return;
  }
  // The ray's stretch through each window's voxels; the march goes segment by segment, each
  // within one window (the finest holding it) or the whole volume, so that a window's
  // parameters are looked up once a segment, not once a sample.
  float windowIn[kMaxWindows], windowOut[kMaxWindows];
  for (int w = 0; w < kMaxWindows; ++w) {
    windowIn[w] = 1e30;
    windowOut[w] = -1e30;
    if (w >= windowCount) continue;
    vec3 a = (windowMin[w] - eye) * inverse, b = (windowMax[w] - eye) * inverse;
    vec3 nearer = min(a, b), farther = max(a, b);
    windowIn[w] = max(max(nearer.x, nearer.y), nearer.z);
    windowOut[w] = min(min(farther.x, farther.y), farther.z);
  }
  float t = tEnter + 0.5 * stepLength;
  while (t < tLeave && sum.a <= 0.99) {
    // The finest window at t, and where its segment ends: where the ray leaves the window or
    // enters a finer one.
    int window = -1;
    for (int w = kMaxWindows - 1; w >= 0; --w)
      if (t >= windowIn[w] && t <= windowOut[w]) window = w;
    float end = tLeave;
    if (window >= 0) end = min(end, windowOut[window]);
    for (int w = 0; w < kMaxWindows; ++w)
      if ((window < 0 || w < window) && windowIn[w] > t) end = min(end, windowIn[w]);
    end = max(end, t + 0.001 * stepLength);  // each segment takes at least one sample
    if (window < 0) {
      t = marchWhole(t, end, direction, inverse, towardLight, halfway, sum);
      continue;
    }
    // Within the window: its parameters, and the next coarser piece at the segment's middle
    // (what its faces blend into).
    float middle = 0.5 * (t + end);
    int coarser = -1;
    for (int w = kMaxWindows - 1; w > window; --w)
      if (middle >= windowIn[w] && middle <= windowOut[w]) coarser = w;
    vec3 scale = windowScale[window], offset = windowOffset[window];
    vec3 origin = windowMin[window], spacing = windowSpacing[window];
    vec3 blendMin = windowBlendMin[window], blendMax = windowBlendMax[window];
    float blend = windowBlend[window], step = windowStep[window];
    float exponent = windowExponent[window];
    ivec3 blocks = windowBlocks[window] - 1;
    int blockZ = windowBlockZ[window];
    float next = t;
    for (; t < end; t = next) {
      next = t + step;
      vec3 world = eye + direction * t;
      vec3 inside = min(world - blendMin, blendMax - world);
      float weight = clamp(min(min(inside.x, inside.y), inside.z) / blend, 0.0, 1.0);
      if (weight >= 1.0) {
        ivec3 block = blockAt(world, origin, spacing, blocks);
        if (texelFetch(windowOccupancy, block + ivec3(0, 0, blockZ), 0).r == 0.0) {
          // Empty: on to where the ray leaves the block.
          next = t + blockExit(world, origin, spacing, block, inverse) + 0.01 * step;
          continue;
        }
      }
      vec3 at = world * scale + offset;
      vec4 voxel = texture(windowVoxels, at);
      if (weight < 1.0) voxel = mix(voxelAt(coarser, world), voxel, weight);
      float alpha = 1.0 - pow(1.0 - min(voxel.a, 0.9999), exponent);
      if (alpha <= 0.0) continue;
      vec3 color = voxel.rgb;
      if (shaded) {
        vec4 encoded = texture(windowNormals, at);
        if (weight < 1.0) encoded = mix(normalAt(coarser, world), encoded, weight);
        color = shade(color, encoded, direction, towardLight, halfway);
      }
      sum.rgb += (1.0 - sum.a) * alpha * color;
      sum.a += (1.0 - sum.a) * alpha;
      if (sum.a > 0.99) break;
    }
  }
  fragmentColor = sum;
}
