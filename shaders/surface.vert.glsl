#version 330 core
// The surface mesh (runtime/gl/renderer.cpp), passed to the fragment stage in view space so
// lighting there needs no world-space light.

layout(location = 0) in vec3 position;  // world space
layout(location = 1) in vec3 normal;    // world space, unit vertex normal

uniform mat4 viewFromWorld;
uniform mat3 viewNormalFromWorld;  // inverse transpose of viewFromWorld's upper 3x3
uniform mat4 clipFromView;

out vec3 viewPosition;
out vec3 viewNormal;

void main() {
  vec4 view = viewFromWorld * vec4(position, 1.0);
  viewPosition = view.xyz;
  viewNormal = viewNormalFromWorld * normal;
  gl_Position = clipFromView * view;
}
