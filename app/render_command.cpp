// `kinvis render`: a mesh (or the built-in distorted ball) -> particles -> frames or a movie,
// headless through EGL, with the exact settings written beside the output.
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <unistd.h>

#include "app/commands.h"
#include "base/error.h"
#include "base/interrupt.h"
#include "base/progress.h"
#include "formats/mesh_reader.h"
#include "runtime/gl/headless_context.h"
#include "runtime/gl/renderer.h"
#include "runtime/mesh_animation.h"
#include "runtime/mesh_curvature.h"
#include "runtime/movie_writer.h"
#include "runtime/procedural_mesh.h"
#include "runtime/render_settings.h"
#include "runtime/surface_mesh.h"

namespace kinvis::app {
namespace {

namespace fs = std::filesystem;

std::string readPresetFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary | std::ios::ate);
  if (!in) throw InputError("cannot open the preset file", path);
  const auto size = static_cast<std::streamoff>(in.tellg());
  if (size > (std::streamoff{1} << 24)) throw InputError("the preset file is over 16 MiB", path);
  std::string text(static_cast<std::size_t>(size), '\0');
  in.seekg(0);
  in.read(text.data(), size);
  if (!in) throw InputError("cannot read the preset file", path);
  return text;
}

RenderSettings resolveSettings(const RenderCommand& command) {
  RenderSettings settings;
  if (!command.preset.empty()) {
    const std::string_view builtIn = builtInPreset(command.preset);
    if (!builtIn.empty()) {
      applyPresetJson(settings, builtIn, "preset " + command.preset);
    } else if (fs::is_regular_file(command.preset)) {
      applyPresetJson(settings, readPresetFile(command.preset), command.preset);
    } else {
      std::string names;
      for (std::string_view name : builtInPresetNames())
        names += (names.empty() ? "" : ", ") + std::string(name);
      throw UsageError("--preset: no built-in preset or file named '" + command.preset + "'",
                       "built-in presets: " + names);
    }
  }
  for (const auto& [key, text] : command.settings) applySettingText(settings, key, text);
  validateSettings(settings);
  return settings;
}

// movie.mp4 -> movie.preset.json; frames/ -> frames.preset.json, beside the output.
fs::path presetPathFor(const fs::path& output) {
  fs::path base = output;
  if (base.has_filename() == false) base = base.parent_path();
  const std::string extension = base.extension().string();
  if (extension == ".mp4" || extension == ".webm") base.replace_extension();
  return base.string() + ".preset.json";
}

void writeTextAtomically(const fs::path& path, const std::string& text) {
  const fs::path temporary = path.string() + ".partial-" + std::to_string(::getpid());
  {
    std::ofstream out(temporary, std::ios::binary | std::ios::trunc);
    out << text;
    out.close();
    if (!out) {
      std::error_code ignored;
      fs::remove(temporary, ignored);
      throw OutputError("cannot write the preset file", path.string());
    }
  }
  std::error_code error;
  fs::rename(temporary, path, error);
  if (error) {
    fs::remove(temporary, error);
    throw OutputError("cannot write the preset file", path.string());
  }
}

// Refuses a job that cannot fit this machine's memory before any work, instead of letting the
// kernel kill it part-way: particles (about 400 bytes each with the simulation's scratch and
// the renderer's buffers), their trails, and the multisampled framebuffer.
void checkMemory(const RenderSettings& settings) {
  const OutputSettings& out = settings.output;
  const double particles = out.particles;
  const double tail = settings.particles.shape == ParticleShape::kPoints ? 0 : out.tailFrames;
  const double pixels = static_cast<double>(out.width) * out.height;
  const double bytes = particles * (400 + 48 * tail) + pixels * (4 * 8 + 8);
  const double physical =
      static_cast<double>(::sysconf(_SC_PHYS_PAGES)) * static_cast<double>(::sysconf(_SC_PAGE_SIZE));
  if (physical > 0 && bytes > 0.8 * physical)
    throw ResourceError("the render needs about " + formatBytes(bytes) + " of memory, more than " +
                            "this machine's " + formatBytes(physical) + " allows",
                        {}, "use fewer --particles, a smaller --size or points instead of trails");
}

}  // namespace

int runRender(const RenderCommand& command) {
  const auto started = std::chrono::steady_clock::now();
  RenderSettings settings = resolveSettings(command);
  checkMemory(settings);
  const OutputSettings& out = settings.output;
  const fs::path presetPath = presetPathFor(command.output);
  if (!command.force && fs::exists(presetPath))
    throw OutputError("the preset file beside the output already exists", presetPath.string(),
                      "use --force to replace it");

  // Open the output first, so a bad path fails before any work.
  std::unique_ptr<FrameSink> sink = openFrameSink(command.output, out.fps, command.force);

  Progress progress(command.progressStyle);
  TriangleMesh triangles = command.input.empty() ? distortedBall() : readMesh(command.input);
  MeshRepairReport report;
  const SurfaceMesh mesh = [&] {
    try {
      return SurfaceMesh::build(std::move(triangles), &report);
    } catch (const InputError& error) {
      // The mesh checks know no file name; the message must name one.
      if (!error.where().empty()) throw;
      throw InputError(error.problem(), command.input.empty() ? "built-in mesh" : command.input,
                       error.hint());
    }
  }();
  if (!report.empty()) progress.note("mesh repaired: " + report.summary());
  const VertexCurvature curvature = vertexPrincipalCurvatures(mesh);
  throwIfInterrupted("render");

  HeadlessContext context;
  Renderer renderer(out.width, out.height);
  renderer.setSurface(mesh);

  MeshAnimation animation(mesh, curvature, settings);
  animation.warmUp();
  Image image;
  progress.beginStage("render", static_cast<std::uint64_t>(out.frames), "frames");
  for (int frame = 0; frame < out.frames; ++frame) {
    throwIfInterrupted("render");
    animation.advanceFrame();
    renderer.render(animation.scene(), image);
    sink->write(image);
    progress.advance(1);
  }
  progress.endStage();
  sink->finish();
  writeTextAtomically(presetPath, presetJson(settings));

  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
  char line[512];
  std::snprintf(line, sizeof line,
                "rendered %d frames of %dx%d with %d particles on %zu faces in %.1f s -> %s "
                "(settings: %s)",
                out.frames, out.width, out.height, out.particles, mesh.faceCount(), seconds,
                sink->path().string().c_str(), presetPath.string().c_str());
  progress.note(line);
  return 0;
}

}  // namespace kinvis::app
