#include "formats/store_inspect.h"

#include <filesystem>

namespace kinvis::store {

namespace {
constexpr std::int64_t kBatchRows = 4096;
}

const char* chunkStatusName(ChunkStatus status) {
  switch (status) {
    case ChunkStatus::kOk:
      return "ok";
    case ChunkStatus::kEmpty:
      return "empty";
    case ChunkStatus::kChecksumMismatch:
      return "checksum mismatch";
    case ChunkStatus::kCorrupt:
      return "corrupt or missing chunk";
  }
  return "?";
}

StoreSummary summarizeStore(const StoreReader& reader, const std::string& path) {
  const StoreMetadata& meta = reader.metadata();
  StoreSummary summary;
  summary.path = path;
  std::error_code error;
  summary.fileBytes = std::filesystem::file_size(path, error);
  summary.sourceBytes =
      static_cast<std::uint64_t>(meta.source.dims.volume()) * scalarTypeSize(meta.source.type);
  const auto samples = static_cast<std::uint64_t>(meta.brickSize) * meta.brickSize * meta.brickSize;
  std::uint64_t bytesPerSample = 0;
  for (Field field : kAllFields)
    bytesPerSample += fieldComponents(field) * fieldComponentBytes(field, meta.scalarType);
  for (std::size_t l = 0; l < meta.levels.size(); ++l) {
    const int level = static_cast<int>(l);
    LevelSummary levelSummary;
    levelSummary.geometry = meta.levels[l];
    levelSummary.bricksTotal = meta.levels[l].bricks.volume();
    const std::int64_t rows = reader.indexRows(level);
    levelSummary.bricksStored = rows;
    for (std::int64_t row = 0; row < rows; row += kBatchRows)
      for (const BrickRecord& record :
           reader.readIndex(level, row, std::min(kBatchRows, rows - row)))
        for (int f = 0; f < kFieldCount; ++f) {
          levelSummary.fieldBytes[f] += record.bytes[f];
          levelSummary.storedBytes += record.bytes[f];
        }
    for (const EmptyRun& run : reader.readEmptyRuns(level))
      levelSummary.bricksEmpty += static_cast<std::int64_t>(run.count);
    levelSummary.uncompressedBytes = static_cast<std::uint64_t>(rows) * samples * bytesPerSample;
    summary.storedBytes += levelSummary.storedBytes;
    summary.uncompressedBytes += levelSummary.uncompressedBytes;
    summary.levels.push_back(levelSummary);
  }
  return summary;
}

VerifyReport verifyStore(const StoreReader& reader, Progress& progress) {
  const StoreMetadata& meta = reader.metadata();
  VerifyReport report;
  std::uint64_t totalChunks = 0;
  for (std::size_t l = 0; l < meta.levels.size(); ++l)
    totalChunks += static_cast<std::uint64_t>(reader.indexRows(static_cast<int>(l))) * kFieldCount;
  progress.beginStage("verify", totalChunks, "chunks");
  for (std::size_t l = 0; l < meta.levels.size(); ++l) {
    const int level = static_cast<int>(l);
    const LevelGeometry& geometry = meta.levels[l];
    const auto totalBricks = static_cast<std::uint64_t>(geometry.bricks.volume());
    // Stored keys and empty runs, merged in key order, must tile [0, totalBricks) exactly.
    const auto runs = reader.readEmptyRuns(level);
    std::size_t runIndex = 0;
    std::uint64_t expectedKey = 0;
    auto consumeRuns = [&](std::uint64_t untilKey) {
      while (runIndex < runs.size() && runs[runIndex].firstKey < untilKey) {
        if (runs[runIndex].firstKey != expectedKey && report.structural.size() < 20)
          report.structural.push_back("level " + std::to_string(level) +
                                      ": empty run starts at brick key " +
                                      std::to_string(runs[runIndex].firstKey) + ", expected " +
                                      std::to_string(expectedKey));
        expectedKey = runs[runIndex].firstKey + runs[runIndex].count;
        ++runIndex;
      }
    };
    const std::int64_t rows = reader.indexRows(level);
    for (std::int64_t row = 0; row < rows; row += kBatchRows) {
      for (const BrickRecord& record :
           reader.readIndex(level, row, std::min(kBatchRows, rows - row))) {
        progress.throwIfCancelled("verify");
        consumeRuns(record.key);
        if (record.key != expectedKey && report.structural.size() < 20)
          report.structural.push_back("level " + std::to_string(level) + ": brick key " +
                                      std::to_string(record.key) + " where " +
                                      std::to_string(expectedKey) + " was expected");
        expectedKey = record.key + 1;
        for (Field field : kAllFields) {
          const ChunkStatus status = reader.verifyChunk(level, record, field);
          ++report.chunksChecked;
          if (status != ChunkStatus::kOk) {
            ++report.problemCount;
            if (report.problems.size() < 100)
              report.problems.push_back(
                  {level, brickFromKey(record.key, geometry.bricks), field, status});
          }
        }
        progress.advance(kFieldCount);
      }
    }
    consumeRuns(totalBricks + 1);
    if (expectedKey != totalBricks && report.structural.size() < 20)
      report.structural.push_back("level " + std::to_string(level) + ": bricks cover keys up to " +
                                  std::to_string(expectedKey) + " of " +
                                  std::to_string(totalBricks));
  }
  progress.endStage();
  return report;
}

}  // namespace kinvis::store
