#include "formats/store_transfer.h"

#include <algorithm>
#include <utility>

namespace kinvis::store {
namespace {

class TransferOverride final : public StoreReader {
 public:
  TransferOverride(std::unique_ptr<StoreReader> store, const TransferFunction& transfer)
      : store_(std::move(store)), transfer_(transfer), metadata_(store_->metadata()) {
    metadata_.transferFunction = transfer_.toJson();
  }

  const StoreMetadata& metadata() const override { return metadata_; }
  bool complete() const override { return store_->complete(); }
  LevelProgress progress(int level) const override { return store_->progress(level); }
  std::int64_t indexRows(int level) const override { return store_->indexRows(level); }
  std::vector<BrickRecord> readIndex(int level, std::int64_t firstRow,
                                     std::int64_t rowCount) const override {
    std::vector<BrickRecord> records = store_->readIndex(level, firstRow, rowCount);
    for (BrickRecord& record : records) reweigh(record);
    return records;
  }
  std::vector<EmptyRun> readEmptyRuns(int level) const override {
    return store_->readEmptyRuns(level);
  }
  std::optional<BrickRecord> findBrick(int level, Index3 brick) const override {
    std::optional<BrickRecord> record = store_->findBrick(level, brick);
    if (record) reweigh(*record);
    return record;
  }
  std::vector<unsigned char> readChunk(int level, Field field, Index3 brick) const override {
    return store_->readChunk(level, field, brick);
  }
  ChunkStatus readBrick(int level, const BrickRecord& record, BrickFields& out) const override {
    const ChunkStatus status = store_->readBrick(level, record, out);
    if (status != ChunkStatus::kOk) return status;
    out.opacity.resize(out.scalar.size());
    for (std::size_t i = 0; i < out.scalar.size(); ++i)
      out.opacity[i] = static_cast<float>(transfer_.opacityAt(out.scalar[i]));
    return status;
  }
  ChunkStatus verifyChunk(int level, const BrickRecord& record, Field field) const override {
    return store_->verifyChunk(level, record, field);
  }

 private:
  void reweigh(BrickRecord& record) const {
    record.opacityMax =
        static_cast<float>(transfer_.maxOpacityOver(record.scalarMin, record.scalarMax));
  }

  std::unique_ptr<StoreReader> store_;
  TransferFunction transfer_;
  StoreMetadata metadata_;
};

}  // namespace

std::unique_ptr<StoreReader> withTransferFunction(std::unique_ptr<StoreReader> store,
                                                  const TransferFunction& transfer) {
  return std::make_unique<TransferOverride>(std::move(store), transfer);
}

std::uint64_t unshownOpaqueBricks(const StoreReader& store, int level,
                                  const TransferFunction& transfer) {
  std::uint64_t count = 0;
  for (const EmptyRun& run : store.readEmptyRuns(level))
    if (transfer.maxOpacityOver(run.scalarMin, run.scalarMax) > 0) count += run.count;
  return count;
}

}  // namespace kinvis::store
