#include <cstdio>

#include <nlohmann/json.hpp>

#include "app/commands.h"
#include "base/error.h"
#include "formats/store_inspect.h"
#include "formats/transfer_function.h"

namespace kinvis::app {

namespace {

const char* encodingOf(store::Field field, const store::StoreMetadata& meta) {
  const bool version1 = meta.formatVersion == 1;
  switch (field) {
    case store::Field::kScalar:
      if (meta.scalarType != ScalarType::kF32) return "source integer type (coarse levels rounded)";
      return version1 ? "float32" : "uint16 over the brick's scalar_min..scalar_max";
    case store::Field::kGradient:
      return version1 ? "3 x int16, x gradient_scale/32767 per brick"
                      : "3 x int16 in [-2047, 2047], x gradient_scale/2047 per brick";
    case store::Field::kCurvature:
      return "2 x float16 (k1, k2) x curvature_length";
    case store::Field::kDirection:
      return version1 ? "3 x int8 snorm (/127), zero = undefined"
                      : "2 x int8 octahedral (z >= 0), (-128, -128) = undefined";
    case store::Field::kOpacity:
      return "uint8 (/255)";
  }
  return "";
}

nlohmann::json toJson(const store::StoreSummary& summary, const store::StoreMetadata& meta) {
  nlohmann::json levels = nlohmann::json::array();
  for (const auto& level : summary.levels) {
    nlohmann::json fieldBytes;
    for (store::Field field : store::kAllFields)
      fieldBytes[store::fieldName(field)] = level.fieldBytes[static_cast<int>(field)];
    levels.push_back(
        {{"dims", {level.geometry.dims.x, level.geometry.dims.y, level.geometry.dims.z}},
         {"spacing",
          {level.geometry.spacing.x, level.geometry.spacing.y, level.geometry.spacing.z}},
         {"origin", {level.geometry.origin.x, level.geometry.origin.y, level.geometry.origin.z}},
         {"bricks", {level.geometry.bricks.x, level.geometry.bricks.y, level.geometry.bricks.z}},
         {"bricks_total", level.bricksTotal},
         {"bricks_stored", level.bricksStored},
         {"bricks_empty", level.bricksEmpty},
         {"stored_bytes", level.storedBytes},
         {"uncompressed_bytes", level.uncompressedBytes},
         {"field_bytes", fieldBytes}});
  }
  nlohmann::json fields;
  for (store::Field field : store::kAllFields)
    fields[store::fieldName(field)] = encodingOf(field, meta);
  nlohmann::json json = {
      {"store", summary.path},
      {"format_version", meta.formatVersion},
      {"kinvis_version", meta.kinvisVersion},
      {"source", meta.source.description},
      {"source_type", std::string(scalarTypeName(meta.source.type))},
      {"scalar_type", std::string(scalarTypeName(meta.scalarType))},
      {"dims", {meta.source.dims.x, meta.source.dims.y, meta.source.dims.z}},
      {"spacing", {meta.source.spacing.x, meta.source.spacing.y, meta.source.spacing.z}},
      {"origin", {meta.source.origin.x, meta.source.origin.y, meta.source.origin.z}},
      {"up_axis", meta.source.upAxis},
      {"value_range", {meta.valueMin, meta.valueMax}},
      {"brick_size", meta.brickSize},
      {"levels", levels},
      {"fields", fields},
      {"file_bytes", summary.fileBytes},
      {"stored_bytes", summary.storedBytes},
      {"uncompressed_bytes", summary.uncompressedBytes},
      {"source_bytes", summary.sourceBytes},
      {"compression_ratio",
       summary.storedBytes ? double(summary.uncompressedBytes) / double(summary.storedBytes) : 0.0},
      {"stored_bytes_per_voxel", double(summary.fileBytes) / double(meta.source.dims.volume())},
      {"transfer_function", nlohmann::json::parse(meta.transferFunction, nullptr, false)},
      {"parameters", nlohmann::json::parse(meta.parameters, nullptr, false)}};
  if (!meta.partitions.empty())
    json["partitions"] = nlohmann::json::parse(store::partitionsToJson(meta.partitions));
  return json;
}

void printText(const store::StoreSummary& summary, const store::StoreMetadata& meta) {
  const auto& s = meta.source;
  std::printf("store        %s (kinvis store format %d, written by kinvis %s)\n",
              summary.path.c_str(), meta.formatVersion, meta.kinvisVersion.c_str());
  std::printf("source       %s (%s)\n", s.description.c_str(),
              std::string(scalarTypeName(s.type)).c_str());
  std::printf("dimensions   %lld x %lld x %lld voxels\n", static_cast<long long>(s.dims.x),
              static_cast<long long>(s.dims.y), static_cast<long long>(s.dims.z));
  std::printf("spacing      %g %g %g\n", s.spacing.x, s.spacing.y, s.spacing.z);
  std::printf("origin       %g %g %g\n", s.origin.x, s.origin.y, s.origin.z);
  if (!s.upAxis.empty())
    std::printf("up axis      %s (towards the head, from the file)\n", s.upAxis.c_str());
  std::printf("value range  %g .. %g\n", meta.valueMin, meta.valueMax);
  std::printf("bricks       %d^3 samples, stride %d (one shared plane between neighbours)\n",
              meta.brickSize, meta.brickSize - 1);
  if (!meta.partitions.empty()) {
    std::printf("partitions   %zu files beside the store (written by as many processes):\n",
                meta.partitions.size());
    for (const store::Partition& partition : meta.partitions)
      std::printf("  %s: level %d, brick keys %llu .. %llu\n", partition.file.c_str(),
                  partition.level, static_cast<unsigned long long>(partition.firstKey),
                  static_cast<unsigned long long>(partition.endKey - 1));
  }
  std::printf("levels       %zu\n", summary.levels.size());
  std::printf("  %-5s %-20s %-14s %10s %10s %12s %7s\n", "level", "dims", "bricks", "stored",
              "empty", "bytes", "ratio");
  for (std::size_t l = 0; l < summary.levels.size(); ++l) {
    const auto& level = summary.levels[l];
    char dims[64], bricks[64];
    std::snprintf(dims, sizeof dims, "%lldx%lldx%lld",
                  static_cast<long long>(level.geometry.dims.x),
                  static_cast<long long>(level.geometry.dims.y),
                  static_cast<long long>(level.geometry.dims.z));
    std::snprintf(bricks, sizeof bricks, "%lldx%lldx%lld",
                  static_cast<long long>(level.geometry.bricks.x),
                  static_cast<long long>(level.geometry.bricks.y),
                  static_cast<long long>(level.geometry.bricks.z));
    std::printf(
        "  %-5zu %-20s %-14s %10lld %10lld %12s %6.2fx\n", l, dims, bricks,
        static_cast<long long>(level.bricksStored), static_cast<long long>(level.bricksEmpty),
        formatBytes(double(level.storedBytes)).c_str(),
        level.storedBytes ? double(level.uncompressedBytes) / double(level.storedBytes) : 0.0);
  }
  std::printf("fields\n");
  for (store::Field field : store::kAllFields)
    std::printf("  %-10s %s\n", store::fieldName(field), encodingOf(field, meta));
  std::printf(
      "size         %s on disk%s, %s of compressed chunks (%.2fx), %.3f bytes per source voxel\n",
      formatBytes(double(summary.fileBytes)).c_str(),
      meta.partitions.empty() ? "" : " (with the partitions)",
      formatBytes(double(summary.storedBytes)).c_str(),
      summary.storedBytes ? double(summary.uncompressedBytes) / double(summary.storedBytes) : 0.0,
      double(summary.fileBytes) / double(s.dims.volume()));
  const TransferFunction transfer = TransferFunction::fromJson(meta.transferFunction, summary.path);
  std::printf("transfer fn  %s: %zu opacity points over %g .. %g\n",
              transfer.name.empty() ? "(unnamed)" : transfer.name.c_str(), transfer.opacity.size(),
              transfer.opacity.front().value, transfer.opacity.back().value);
}

}  // namespace

// The scalar's percentiles and histogram over the coarsest level, for designing a transfer
// function: the values where its opacity should rise.
void printDistribution(const store::ScalarDistribution& d) {
  std::printf("scalar       level %d, %llu voxels of stored bricks:", d.level,
              static_cast<unsigned long long>(d.voxels));
  for (std::size_t p = 0; p < d.percentiles.size(); ++p)
    std::printf(" %g%% %g%s", store::ScalarDistribution::kPercents[p], d.percentiles[p],
                p + 1 < d.percentiles.size() ? "," : "\n");
  if (d.voxels == 0) {
    std::printf("\n");
    return;
  }
  const std::uint64_t most = *std::max_element(d.histogram.begin(), d.histogram.end());
  const double width = (d.histogramHigh - d.histogramLow) / static_cast<double>(d.histogram.size());
  for (std::size_t bin = 0; bin < d.histogram.size(); ++bin) {
    const int bar =
        most > 0
            ? static_cast<int>(
                  40.0 * static_cast<double>(d.histogram[bin]) / static_cast<double>(most) + 0.5)
            : 0;
    std::printf("  %12g  %-40s %llu\n", d.histogramLow + width * static_cast<double>(bin),
                std::string(static_cast<std::size_t>(bar), '#').c_str(),
                static_cast<unsigned long long>(d.histogram[bin]));
  }
}

nlohmann::json distributionJson(const store::ScalarDistribution& d) {
  nlohmann::json percentiles = nlohmann::json::object();
  for (std::size_t p = 0; p < d.percentiles.size(); ++p)
    percentiles[std::to_string(static_cast<int>(store::ScalarDistribution::kPercents[p]))] =
        d.percentiles[p];
  return {{"level", d.level},
          {"voxels", d.voxels},
          {"min", d.min},
          {"max", d.max},
          {"percentiles", percentiles},
          {"histogram_range", {d.histogramLow, d.histogramHigh}},
          {"histogram", d.histogram}};
}

int runInfo(const InfoCommand& command) {
  const auto reader = store::StoreReader::open(command.store);
  const store::StoreSummary summary = store::summarizeStore(*reader, command.store);
  const store::ScalarDistribution distribution =
      store::scalarDistribution(*reader, static_cast<int>(reader->metadata().levels.size()) - 1);
  nlohmann::json json;
  if (command.json) {
    json = toJson(summary, reader->metadata());
    json["scalar_distribution"] = distributionJson(distribution);
  } else {
    printText(summary, reader->metadata());
    printDistribution(distribution);
  }
  int exitCode = 0;
  if (command.verify) {
    CommandProgress progress(command.json ? ProgressStyle::kQuiet : command.progressStyle);
    const store::VerifyReport report = store::verifyStore(*reader, progress);
    const bool ok = report.problemCount == 0 && report.structural.empty();
    const bool checksummed = report.checksums == store::VerifyReport::Checksums::kPresent;
    if (command.json) {
      nlohmann::json problems = nlohmann::json::array();
      for (const auto& problem : report.problems)
        problems.push_back({{"level", problem.level},
                            {"brick", {problem.brick.x, problem.brick.y, problem.brick.z}},
                            {"field", store::fieldName(problem.field)},
                            {"status", store::chunkStatusName(problem.status)}});
      json["verify"] = {{"ok", ok},
                        {"chunks_checked", report.chunksChecked},
                        {"problem_count", report.problemCount},
                        {"problems", problems},
                        {"structural", report.structural},
                        {"checksums", checksummed ? "present" : "absent"}};
    } else {
      for (const auto& problem : report.problems)
        std::printf("verify: level %d brick (%lld, %lld, %lld) %s: %s\n", problem.level,
                    static_cast<long long>(problem.brick.x),
                    static_cast<long long>(problem.brick.y),
                    static_cast<long long>(problem.brick.z), store::fieldName(problem.field),
                    store::chunkStatusName(problem.status));
      for (const auto& line : report.structural) std::printf("verify: %s\n", line.c_str());
      std::printf(
          "verify       %s: %lld chunks checked, %lld bad; %s\n", ok ? "ok" : "FAILED",
          static_cast<long long>(report.chunksChecked), static_cast<long long>(report.problemCount),
          checksummed ? "index and metadata checksums checked"
                      : "no index or metadata checksums (a store written before kinvis had them)");
    }
    if (!ok) {
      std::fprintf(stderr,
                   "kinvis: %s: verification failed (%lld bad chunks, %zu problems in "
                   "its tables or metadata)\n",
                   command.store.c_str(), static_cast<long long>(report.problemCount),
                   report.structural.size());
      exitCode = static_cast<int>(ExitCode::kBadInput);
    }
  }
  if (command.json) std::printf("%s\n", json.dump(2).c_str());
  return exitCode;
}

}  // namespace kinvis::app
