#include "formats/store_transfer.h"

#include <algorithm>
#include <nlohmann/json.hpp>

namespace kinvis::store {

std::uint64_t unshownOpaqueBricks(const StoreReader& store, int level,
                                  const TransferFunction& transfer) {
  std::uint64_t count = 0;
  for (const EmptyRun& run : store.readEmptyRuns(level))
    if (transfer.maxOpacityOver(run.scalarMin, run.scalarMax) > 0) count += run.count;
  return count;
}

bool showsWithoutDerivedFields(const StoreMetadata& meta, const TransferFunction& transfer) {
  const auto parameters = nlohmann::json::parse(meta.parameters, nullptr, false);
  // Version 1, and --derived-fields everywhere, keep them at every sample.
  if (!parameters.is_object() || parameters.value("derived_fields", "") != "near visible values")
    return false;
  const auto own =
      TransferFunction::fromJson(meta.transferFunction, "the store").nonZeroIntervals();
  for (const auto& interval : transfer.nonZeroIntervals()) {
    // Only the data's values matter. (Plain variables: clang 14 cannot capture bindings.)
    const double low = std::max(interval[0], meta.valueMin);
    const double high = std::min(interval[1], meta.valueMax);
    if (low > high) continue;
    const bool inside = std::any_of(own.begin(), own.end(), [&](const auto& kept) {
      return kept[0] <= low && high <= kept[1];
    });
    if (!inside) return true;
  }
  return false;
}

}  // namespace kinvis::store
