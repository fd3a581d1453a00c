#include "formats/store_transfer.h"

namespace kinvis::store {

std::uint64_t unshownOpaqueBricks(const StoreReader& store, int level,
                                  const TransferFunction& transfer) {
  std::uint64_t count = 0;
  for (const EmptyRun& run : store.readEmptyRuns(level))
    if (transfer.maxOpacityOver(run.scalarMin, run.scalarMax) > 0) count += run.count;
  return count;
}

}  // namespace kinvis::store
