#include "app/commands.h"
#include "formats/raw_writer.h"

namespace kinvis::app {

int runGenerate(const GenerateCommand& command) {
  ProceduralVolume volume(command.params);
  // Progress goes to stderr, so a volume written to stdout stays clean.
  CommandProgress progress(command.progressStyle == ProgressStyle::kJson ? ProgressStyle::kPlain
                                                                         : command.progressStyle);
  writeRawVolume(volume, command.output, command.force, std::uint64_t(64) << 20, progress);
  if (command.output != "-") {
    const VolumeInfo& info = volume.info();
    std::fprintf(stderr,
                 "wrote %s: %lldx%lldx%lld %s (preprocess with --dims %lld %lld %lld --type %s "
                 "--spacing %g %g %g)\n",
                 command.output.c_str(), static_cast<long long>(info.dims.x),
                 static_cast<long long>(info.dims.y), static_cast<long long>(info.dims.z),
                 std::string(scalarTypeName(info.type)).c_str(),
                 static_cast<long long>(info.dims.x), static_cast<long long>(info.dims.y),
                 static_cast<long long>(info.dims.z),
                 std::string(scalarTypeName(info.type)).c_str(), info.spacing.x, info.spacing.y,
                 info.spacing.z);
  }
  return 0;
}

}  // namespace kinvis::app
