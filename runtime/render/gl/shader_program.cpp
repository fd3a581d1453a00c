#include "runtime/render/gl/shader_program.h"

#include <epoxy/gl.h>

#include <algorithm>
#include <regex>
#include <sstream>
#include <vector>

#include "base/check.h"
#include "runtime/render/gl/graphics_error.h"
#include "runtime/render/gl/shader_sources.h"

namespace kinvis {
namespace {

std::string displayName(std::string_view name) {
  return "shaders/" + std::string(name);
}

std::string infoLog(GLuint object, bool isProgram) {
  GLint length = 0;
  if (isProgram)
    glGetProgramiv(object, GL_INFO_LOG_LENGTH, &length);
  else
    glGetShaderiv(object, GL_INFO_LOG_LENGTH, &length);
  std::vector<char> text(static_cast<std::size_t>(std::max(length, 1)));
  if (isProgram)
    glGetProgramInfoLog(object, length, nullptr, text.data());
  else
    glGetShaderInfoLog(object, length, nullptr, text.data());
  return std::string(text.data());
}

// The first line that reports an error (else the first line), and how many others follow.
std::string firstErrorLine(const std::string& annotated) {
  std::istringstream lines(annotated);
  std::string line, first, firstAny;
  int count = 0;
  while (std::getline(lines, line)) {
    if (line.empty()) continue;
    ++count;
    if (firstAny.empty()) firstAny = line;
    if (first.empty() && line.find("error") != std::string::npos) first = line;
  }
  if (first.empty()) first = firstAny;
  if (count > 1) first += " (and " + std::to_string(count - 1) + " more lines)";
  return first;
}

GLuint compile(GLenum stage, std::string_view name, std::string_view source) {
  KINVIS_CHECK(!source.empty());
  const GLuint shader = glCreateShader(stage);
  const GLchar* text = source.data();
  const GLint length = static_cast<GLint>(source.size());
  glShaderSource(shader, 1, &text, &length);
  glCompileShader(shader);
  GLint ok = GL_FALSE;
  glGetShaderiv(shader, GL_COMPILE_STATUS, &ok);
  if (ok != GL_TRUE) {
    const std::string log = annotateShaderLog(displayName(name), infoLog(shader, false));
    glDeleteShader(shader);
    throw ShaderCompileError("shader does not compile: " + firstErrorLine(log), log);
  }
  return shader;
}

std::string_view embedded(std::string_view name) {
  const std::string_view source = shaderSource(name);
  // The names are compiled in; a miss is a typo in kinvis, not a user's problem.
  if (source.empty())
    detail::checkFailed(__FILE__, __LINE__, "shaderSource(name) exists", std::string(name));
  return source;
}

}  // namespace

std::string annotateShaderLog(std::string_view fileName, std::string_view log) {
  // Mesa: "0:12(3): error: ..."; NVIDIA: "0(12) : error C0000: ..."; AMD and others:
  // "ERROR: 0:12: ...". The leading 0 is the source string index, always 0 here.
  static const std::regex mesa(R"(^\s*\d+:(\d+)\((\d+)\):\s*(.*)$)");
  static const std::regex nvidia(R"(^\s*\d+\((\d+)\)\s*:\s*(.*)$)");
  static const std::regex generic(R"(^\s*(ERROR|WARNING):\s*\d+:(\d+):\s*(.*)$)");
  const std::string file(fileName);
  std::istringstream lines{std::string(log)};
  std::string line, out;
  while (std::getline(lines, line)) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty()) continue;
    std::smatch match;
    if (std::regex_match(line, match, mesa))
      out += file + ":" + match[1].str() + ":" + match[2].str() + ": " + match[3].str();
    else if (std::regex_match(line, match, nvidia))
      out += file + ":" + match[1].str() + ": " + match[2].str();
    else if (std::regex_match(line, match, generic))
      out += file + ":" + match[2].str() + ": " +
             (match[1].str() == "ERROR" ? "error: " : "warning: ") + match[3].str();
    else
      out += file + ": " + line;
    out += '\n';
  }
  return out;
}

ShaderProgram::ShaderProgram(std::string_view vertexName, std::string_view fragmentName)
    : ShaderProgram(vertexName, embedded(vertexName), fragmentName, embedded(fragmentName)) {}

ShaderProgram::ShaderProgram(std::string_view vertexName, std::string_view vertexSource,
                             std::string_view fragmentName, std::string_view fragmentSource) {
  const GLuint vertex = compile(GL_VERTEX_SHADER, vertexName, vertexSource);
  GLuint fragment = 0;
  try {
    fragment = compile(GL_FRAGMENT_SHADER, fragmentName, fragmentSource);
  } catch (...) {
    glDeleteShader(vertex);
    throw;
  }
  program_ = glCreateProgram();
  glAttachShader(program_, vertex);
  glAttachShader(program_, fragment);
  glLinkProgram(program_);
  glDeleteShader(vertex);
  glDeleteShader(fragment);
  GLint ok = GL_FALSE;
  glGetProgramiv(program_, GL_LINK_STATUS, &ok);
  if (ok != GL_TRUE) {
    const std::string pair = displayName(vertexName) + " + " + displayName(fragmentName);
    const std::string log = annotateShaderLog(pair, infoLog(program_, true));
    glDeleteProgram(program_);
    program_ = 0;
    throw ShaderCompileError("shader program does not link: " + firstErrorLine(log), log);
  }
}

ShaderProgram::~ShaderProgram() {
  if (program_ != 0) glDeleteProgram(program_);
}

int ShaderProgram::uniform(const char* name) const {
  return glGetUniformLocation(program_, name);
}

}  // namespace kinvis
