#version 330 core
// Fast approximate anti-aliasing (after Lottes 2009, FXAA's console variant) of the surface and
// the tails, drawn one sample a pixel: where the luma of a pixel and its four diagonal
// neighbours spans enough contrast, the direction along the edge is estimated from the
// diagonals, and the pixel replaced by the mean of four samples along it, two within half a
// pixel and two up to kSpanMax pixels away, or of the near two alone where the far ones cross
// into another feature. No search along the edge, as FXAA's quality variant makes: on the
// software renderer (llvmpipe) that variant took 42 ms a 1280x720 frame, four times what
// multisampling takes; this one takes about 11, against 17 for four samples (benchmarks/).

uniform sampler2D colour;  // linear filtering, clamped to the edge
uniform vec2 texelSize;    // 1 / the target's size

out vec4 fragColour;

const float kContrastThreshold = 0.0312;  // absolute: darker edges are left alone
const float kRelativeThreshold = 0.125;   // of the brightest luma around
const float kSharpness = 8.0;             // how little the far samples may turn off the edge
const float kSpanMax = 4.0;               // pixels

float luma(vec4 c) { return dot(c.rgb, vec3(0.299, 0.587, 0.114)); }

void main() {
  ivec2 pixel = ivec2(gl_FragCoord.xy);
  ivec2 last = textureSize(colour, 0) - 1;
  vec4 centre = texelFetch(colour, pixel, 0);
  float lM = luma(centre);
  float lNW = luma(texelFetch(colour, clamp(pixel + ivec2(-1, 1), ivec2(0), last), 0));
  float lNE = luma(texelFetch(colour, clamp(pixel + ivec2(1, 1), ivec2(0), last), 0));
  float lSW = luma(texelFetch(colour, clamp(pixel + ivec2(-1, -1), ivec2(0), last), 0));
  float lSE = luma(texelFetch(colour, clamp(pixel + ivec2(1, -1), ivec2(0), last), 0));
  float lMin = min(lM, min(min(lNW, lNE), min(lSW, lSE)));
  float lMax = max(lM, max(max(lNW, lNE), max(lSW, lSE)));
  if (lMax - lMin < max(kContrastThreshold, lMax * kRelativeThreshold)) {
    fragColour = centre;
    return;
  }
  // Along the edge: perpendicular to the luma's gradient over the diagonals.
  float southWestMinusNorthEast = lSW - lNE;
  float southEastMinusNorthWest = lSE - lNW;
  vec2 along = vec2(southWestMinusNorthEast + southEastMinusNorthWest,
                    southWestMinusNorthEast - southEastMinusNorthWest);
  along = normalize(along + vec2(1e-6, 0.0));
  vec2 uv = gl_FragCoord.xy * texelSize;
  vec4 near = texture(colour, uv - 0.5 * along * texelSize) +
              texture(colour, uv + 0.5 * along * texelSize);
  // Not 0 along an axis: there the far samples go kSpanMax pixels along it.
  float shortest = max(min(abs(along.x), abs(along.y)) * kSharpness, 1e-6);
  vec2 farAlong = clamp(along / shortest, -kSpanMax, kSpanMax);
  vec4 far = texture(colour, uv - farAlong * texelSize) + texture(colour, uv + farAlong * texelSize);
  vec4 four = 0.25 * (near + far);
  float lFour = luma(four);
  vec4 result = (lFour < lMin || lFour > lMax) ? 0.5 * near : four;
  fragColour = vec4(result.rgb, centre.a);
}
