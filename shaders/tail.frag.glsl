#version 330 core
// Comet tails and trails: the colour and fade the vertex stage worked out; multisampling
// smooths the edges.

in vec4 litColor;

out vec4 fragmentColor;

void main() {
  fragmentColor = litColor;
}
