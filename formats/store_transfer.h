// A store seen through another transfer function than the one it was preprocessed with
// (`kinvis render --tf`, issue 12; a viewer's transfer-function editor, issue 14): the runtime
// derives opacity from the scalar as it samples (BrickCache::setTransferFunction). Only stored
// bricks can be shown: those the store's own function made wholly transparent were never
// written (STORE.md), and unshownOpaqueBricks counts what the new function would need of them;
// and from format version 2 a store keeps its derived fields only near values its own function
// shows, unless preprocessed with --derived-fields everywhere (showsWithoutDerivedFields).
#pragma once

#include <cstdint>

#include "formats/store.h"
#include "formats/transfer_function.h"

namespace kinvis::store {

// Bricks of `level` that the store did not keep (empty under its own transfer function) whose
// scalar range `transfer` gives some opacity.
std::uint64_t unshownOpaqueBricks(const StoreReader& store, int level,
                                  const TransferFunction& transfer);

// Whether `transfer` gives opacity to values of the data where the store kept no gradient,
// curvatures or direction (those its own function gives none, when it keeps them only near
// what that function shows): particles do not live there.
bool showsWithoutDerivedFields(const StoreMetadata& meta, const TransferFunction& transfer);

}  // namespace kinvis::store
