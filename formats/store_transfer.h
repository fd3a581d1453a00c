// A store seen through another transfer function than the one it was preprocessed with
// (`kinvis render --tf`, issue 12): every opacity is the new function of the stored scalar,
// recomputed as each brick is read, and each index record's opacityMax is the function's
// largest over the brick's scalar range, so the seeder, the sampler, the cache and the context
// all see the new surfaces without a new store. Only stored bricks can be shown: those the
// store's own function made wholly transparent were never written (STORE.md), and
// unshownOpaqueBricks counts what the new function would need of them.
#pragma once

#include <cstdint>
#include <memory>

#include "formats/store.h"
#include "formats/transfer_function.h"

namespace kinvis::store {

std::unique_ptr<StoreReader> withTransferFunction(std::unique_ptr<StoreReader> store,
                                                  const TransferFunction& transfer);

// Bricks of `level` that the store did not keep (empty under its own transfer function) whose
// scalar range `transfer` gives some opacity.
std::uint64_t unshownOpaqueBricks(const StoreReader& store, int level,
                                  const TransferFunction& transfer);

}  // namespace kinvis::store
