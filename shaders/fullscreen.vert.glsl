#version 330 core
// One triangle over the whole viewport, from gl_VertexID alone (no vertex buffer), for the
// passes that shade every pixel: the volume's ray-marching (volume.frag.glsl) and FXAA
// (fxaa.frag.glsl).

void main() {
  vec2 corner = vec2(float((gl_VertexID << 1) & 2), float(gl_VertexID & 2));
  gl_Position = vec4(corner * 2.0 - 1.0, 0.0, 1.0);
}
