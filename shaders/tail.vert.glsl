#version 330 core
// Comet tails and trails (Lum et al. 2002, §3.6): every segment between consecutive history
// positions becomes a quad (two triangles, six vertices) widened in screen space. There are no
// vertex attributes: vertex v belongs to segment v / 6, which is segment
// (v / 6) % (tailLength - 1) of particle (v / 6) / (tailLength - 1), and the data is fetched
// from buffer textures. One plain draw call of 6 vertices a segment runs far faster on llvmpipe
// than instancing one quad per segment.

uniform samplerBuffer tailPositions;  // R32F, 3 floats each: tail[i * tailLength + j]
uniform samplerBuffer particleColors;  // RGBA32F, one per particle
uniform samplerBuffer particleNormals;  // R32F, 3 floats per particle; read when hasNormals
uniform samplerBuffer particleRadii;    // R32F, one world radius per particle; sizeMode == 2

uniform mat4 viewFromWorld;
uniform mat3 viewNormalFromWorld;
uniform mat4 clipFromView;
uniform vec2 viewportSize;  // pixels
uniform int tailLength;
uniform bool hasNormals;
uniform int sizeMode;       // 0 constant pixels, 1 uniform world radius, 2 per-particle radius
uniform float pixelDiameter;
uniform float worldRadius;
uniform float lineWidthPixels;  // used when taper == 0
uniform float taper;            // 1: width and alpha fall to 0 at the oldest position (comets)
uniform float depthOffsetRadii;
uniform vec4 phongTerms;
uniform vec3 towardLight;
uniform vec3 lightColor;

out vec4 litColor;

const vec4 kDropped = vec4(2.0, 2.0, 2.0, 1.0);  // outside the clip volume
// Quad corner of each of the six vertices: bit 1 is the segment's far end, bit 0 the side.
const int kCorner[6] = int[6](0, 1, 2, 2, 1, 3);

vec3 fetchVec3(samplerBuffer buffer, int index) {
  return vec3(texelFetch(buffer, 3 * index).r, texelFetch(buffer, 3 * index + 1).r,
              texelFetch(buffer, 3 * index + 2).r);
}

float pixelsPerUnitAt(vec4 view) {
  return clipFromView[1][1] * viewportSize.y * 0.5 / max(-view.z, 1e-6);
}

float widthAt(float age, float pixelsPerUnit, float radius) {
  if (taper == 0.0) return lineWidthPixels;
  float headDiameter = sizeMode == 0 ? pixelDiameter
                                     : 2.0 * (sizeMode == 1 ? worldRadius : radius) *
                                           pixelsPerUnit;
  return max(headDiameter, 1.0) * (1.0 - age);
}

// The heads' depth offset (particle.vert.glsl), scaled by the tail's width at that end.
vec4 clipWithDepthOffset(vec4 view, float widthPixels, float pixelsPerUnit) {
  float viewRadius = 0.5 * max(widthPixels, 1.0) / pixelsPerUnit;
  return clipFromView * vec4(view.xyz + normalize(-view.xyz) * viewRadius * depthOffsetRadii, 1.0);
}

void main() {
  int segments = tailLength - 1;
  int segmentIndex = gl_VertexID / 6;
  int particle = segmentIndex / segments;
  int segment = segmentIndex - particle * segments;
  int corner = kCorner[gl_VertexID - segmentIndex * 6];
  bool atEnd = (corner & 2) != 0;
  float side = (corner & 1) != 0 ? 1.0 : -1.0;
  // Age runs 0 at the newest position to 1 at the oldest.
  float ageA = float(segment) / float(segments);
  float ageB = float(segment + 1) / float(segments);

  int first = particle * tailLength + segment;
  vec4 viewA = viewFromWorld * vec4(fetchVec3(tailPositions, first), 1.0);
  vec4 viewB = viewFromWorld * vec4(fetchVec3(tailPositions, first + 1), 1.0);
  float radius = sizeMode == 2 ? texelFetch(particleRadii, particle).r : 0.0;
  float pixelsPerUnitA = pixelsPerUnitAt(viewA);
  float pixelsPerUnitB = pixelsPerUnitAt(viewB);
  float widthA = widthAt(ageA, pixelsPerUnitA, radius);
  float widthB = widthAt(ageB, pixelsPerUnitB, radius);
  vec4 clipA = clipWithDepthOffset(viewA, widthA, pixelsPerUnitA);
  vec4 clipB = clipWithDepthOffset(viewB, widthB, pixelsPerUnitB);
  vec2 along = clipB.xy / clipB.w * 0.5 * viewportSize - clipA.xy / clipA.w * 0.5 * viewportSize;
  // Zero-length segments (a young particle's repeated birth position) and segments reaching
  // behind the camera draw nothing.
  if (viewA.z >= 0.0 || viewB.z >= 0.0 || dot(along, along) < 1e-8) {
    gl_Position = kDropped;
    litColor = vec4(0.0);
    return;
  }
  vec2 across = normalize(vec2(-along.y, along.x));
  vec4 clip = atEnd ? clipB : clipA;
  float widthPixels = atEnd ? widthB : widthA;
  clip.xy += across * side * widthPixels / viewportSize * clip.w;
  gl_Position = clip;

  vec4 color = texelFetch(particleColors, particle);
  vec3 rgb = color.rgb;
  // As for the heads, a zero normal means unlit.
  vec3 normal = hasNormals ? fetchVec3(particleNormals, particle) : vec3(0.0);
  if (dot(normal, normal) > 0.25) {
    vec4 view = atEnd ? viewB : viewA;
    vec3 towardEye = normalize(-view.xyz);
    vec3 n = normalize(viewNormalFromWorld * normal);
    if (dot(n, towardEye) < 0.0) n = -n;
    float diffuse = max(dot(n, towardLight), 0.0);
    float specular = 0.0;
    if (diffuse > 0.0)
      specular = pow(max(dot(reflect(-towardLight, n), towardEye), 0.0), phongTerms.w);
    rgb = lightColor * (color.rgb * (phongTerms.x + phongTerms.y * diffuse) +
                        phongTerms.z * specular);
  }
  litColor = vec4(rgb, color.a * (1.0 - taper * (atEnd ? ageB : ageA)));
}
