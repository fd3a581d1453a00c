#version 330 core
// A round screen-aligned disc whose edge fades over its outermost pixel.

in vec4 litColor;
in float diameterPixels;

out vec4 fragmentColor;

void main() {
  float radius = length(gl_PointCoord * 2.0 - 1.0);  // 0 at the centre, 1 at the rim
  float feather = min(2.0 / diameterPixels, 1.0);  // one pixel, in units of the radius
  float coverage = 1.0 - smoothstep(1.0 - feather, 1.0, radius);
  if (coverage <= 0.0) discard;
  fragmentColor = vec4(litColor.rgb, litColor.a * coverage);
}
