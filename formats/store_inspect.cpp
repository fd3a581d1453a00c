#include "formats/store_inspect.h"

#include <tbb/parallel_for.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <filesystem>

#include "base/check.h"

namespace kinvis::store {

namespace {
constexpr std::int64_t kBatchRows = 4096;
// Bricks whose chunks are verified in parallel before the next piece starts.
constexpr std::size_t kVerifyPiece = 64;
constexpr std::size_t kFields = kFieldCount;
}  // namespace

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
  // A partitioned store's bytes are mostly in its partition files, beside it.
  for (const Partition& partition : meta.partitions) {
    const auto bytes = std::filesystem::file_size(
        std::filesystem::path(path).parent_path() / partition.file, error);
    if (!error) summary.fileBytes += bytes;
  }
  summary.sourceBytes =
      static_cast<std::uint64_t>(meta.source.dims.volume()) * scalarTypeSize(meta.source.type);
  const auto samples = static_cast<std::uint64_t>(meta.brickSize) * meta.brickSize * meta.brickSize;
  std::uint64_t bytesPerSample = 0;
  for (Field field : kAllFields)
    bytesPerSample += static_cast<std::uint64_t>(fieldComponents(field, meta.formatVersion)) *
                      fieldComponentBytes(field, meta);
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
  auto structural = [&](const std::string& problem) {
    if (report.structural.size() < 20) report.structural.push_back(problem);
  };
  // Issue 13: the metadata and each level's index carry checksums of their own.
  if (meta.metadataCrc32) {
    report.checksums = VerifyReport::Checksums::kPresent;
    const std::uint32_t computed = metadataChecksum(meta);
    if (computed != *meta.metadataCrc32)
      structural("the store's metadata attributes do not match their checksum (metadata_crc32 " +
                 std::to_string(*meta.metadataCrc32) + ", computed " + std::to_string(computed) +
                 "): an attribute was changed");
  }
  for (const auto& [name, text] :
       {std::pair<const char*, const std::string&>{"transfer_function", meta.transferFunction},
        {"parameters", meta.parameters},
        {"compression", meta.compressionJson}})
    if (!nlohmann::json::accept(text))
      structural(std::string("the '") + name + "' attribute is not valid JSON");
  for (std::size_t l = 0; l < meta.levels.size(); ++l) {
    const int level = static_cast<int>(l);
    const LevelGeometry& geometry = meta.levels[l];
    const auto totalBricks = static_cast<std::uint64_t>(geometry.bricks.volume());
    // Stored keys and empty runs, merged in key order, must tile [0, totalBricks) exactly.
    const auto runs = reader.readEmptyRuns(level);
    RecordChecksum indexSum, emptySum;
    for (const EmptyRun& run : runs) emptySum.add(run);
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
      const std::vector<BrickRecord> records =
          reader.readIndex(level, row, std::min(kBatchRows, rows - row));
      // Each piece's chunks read, checked and decoded on all cores (issue 16: one at a time,
      // decoding took most of the time; reads take turns under the HDF5 lock), then taken in
      // order, so the report does not depend on the threads.
      std::vector<ChunkStatus> statuses;
      for (std::size_t first = 0; first < records.size(); first += kVerifyPiece) {
        progress.throwIfCancelled("verify");
        const std::size_t end = std::min(first + kVerifyPiece, records.size());
        statuses.assign((end - first) * kFields, ChunkStatus::kOk);
        tbb::parallel_for(std::size_t{0}, statuses.size(), [&](std::size_t c) {
          if (progress.cancelled()) return;
          statuses[c] =
              reader.verifyChunk(level, records[first + c / kFields], kAllFields[c % kFields]);
        });
        progress.throwIfCancelled("verify");
        for (std::size_t k = first; k < end; ++k) {
          const BrickRecord& record = records[k];
          indexSum.add(record);
          consumeRuns(record.key);
          if (record.key != expectedKey && report.structural.size() < 20)
            report.structural.push_back("level " + std::to_string(level) + ": brick key " +
                                        std::to_string(record.key) + " where " +
                                        std::to_string(expectedKey) + " was expected");
          expectedKey = record.key + 1;
          for (int f = 0; f < kFieldCount; ++f) {
            const Field field = kAllFields[static_cast<std::size_t>(f)];
            const ChunkStatus status =
                statuses[(k - first) * kFields + static_cast<std::size_t>(f)];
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
    }
    consumeRuns(totalBricks + 1);
    auto compare = [&](const std::optional<std::uint32_t>& stored, std::uint32_t computed,
                       const char* table) {
      if (stored && *stored != computed)
        structural("level " + std::to_string(level) + ": the " + table +
                   " does not match its checksum (" + std::to_string(*stored) + ", computed " +
                   std::to_string(computed) + "): a row was changed");
    };
    if (l < meta.indexCrc32.size()) compare(meta.indexCrc32[l], indexSum.value(), "brick index");
    if (l < meta.emptyCrc32.size())
      compare(meta.emptyCrc32[l], emptySum.value(), "table of empty runs");
    if (expectedKey != totalBricks && report.structural.size() < 20)
      report.structural.push_back("level " + std::to_string(level) + ": bricks cover keys up to " +
                                  std::to_string(expectedKey) + " of " +
                                  std::to_string(totalBricks));
  }
  progress.endStage();
  return report;
}

ScalarDistribution scalarDistribution(const StoreReader& reader, int level, int bins) {
  const StoreMetadata& meta = reader.metadata();
  KINVIS_CHECK(level >= 0 && level < static_cast<int>(meta.levels.size()));
  KINVIS_CHECK(bins > 0);
  const LevelGeometry& geometry = meta.levels[static_cast<std::size_t>(level)];
  const int b = meta.brickSize;
  std::vector<float> values;
  BrickFields fields;
  for (const BrickRecord& record : reader.readIndex(level, 0, reader.indexRows(level))) {
    if (reader.readBrick(level, record, fields) != ChunkStatus::kOk) continue;
    const Index3 brick = brickFromKey(record.key, geometry.bricks);
    const Index3 count = ownedSampleCounts(geometry, b, brick);
    for (std::int64_t z = 0; z < count[2]; ++z)
      for (std::int64_t y = 0; y < count[1]; ++y)
        for (std::int64_t x = 0; x < count[0]; ++x)
          values.push_back(fields.scalar[static_cast<std::size_t>(x + b * (y + b * z))]);
  }
  ScalarDistribution result;
  result.level = level;
  result.voxels = values.size();
  result.histogramLow = meta.valueMin;
  result.histogramHigh = meta.valueMax;
  result.histogram.assign(static_cast<std::size_t>(bins), 0);
  if (values.empty()) return result;
  const double width = (result.histogramHigh - result.histogramLow) / bins;
  for (float v : values) {
    const double at = width > 0 ? (v - result.histogramLow) / width : 0;
    const auto bin = static_cast<std::size_t>(std::clamp(at, 0.0, bins - 1.0));
    ++result.histogram[bin];
  }
  std::sort(values.begin(), values.end());
  result.min = values.front();
  result.max = values.back();
  for (std::size_t p = 0; p < result.percentiles.size(); ++p) {
    const double rank =
        ScalarDistribution::kPercents[p] / 100 * static_cast<double>(values.size() - 1);
    result.percentiles[p] = values[static_cast<std::size_t>(std::lround(rank))];
  }
  return result;
}

}  // namespace kinvis::store
