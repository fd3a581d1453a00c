// A hash table from 64-bit keys to small values, for bookkeeping that looks up the same few
// thousand keys (bricks, cells) hundreds of thousands of times a step: one array of slots,
// open addressing with linear probing, Fibonacci hashing, at most half full. Clearing keeps
// the memory, so a table refilled every step allocates only while it grows; a look-up costs
// one or two cache lines, where std::unordered_map chases a node per entry and allocates
// each. The key ~0 (kEmptyKey, which callers use for "no brick") cannot be stored.
#pragma once

#include <algorithm>
#include <bit>
#include <cstdint>
#include <utility>
#include <vector>

#include "base/check.h"

namespace kinvis {

template <typename Value>
class KeyTable {
 public:
  static constexpr std::uint64_t kEmptyKey = ~std::uint64_t{0};

  std::size_t size() const { return size_; }
  bool empty() const { return size_ == 0; }
  // Removes every entry and keeps the slots: O(slots) when not empty already.
  void clear() {
    if (size_ == 0) return;
    std::fill(slots_.begin(), slots_.end(), Slot{kEmptyKey, Value{}});
    size_ = 0;
  }

  // The value stored for `key`, inserting `value` first when there is none, and whether it
  // was inserted. The reference holds until the next insertion.
  std::pair<Value&, bool> tryEmplace(std::uint64_t key, Value value) {
    KINVIS_DCHECK(key != kEmptyKey);
    if (2 * (size_ + 1) > slots_.size()) grow();
    std::size_t at = home(key);
    while (slots_[at].key != key) {
      if (slots_[at].key == kEmptyKey) {
        slots_[at] = {key, std::move(value)};
        ++size_;
        return {slots_[at].value, true};
      }
      at = (at + 1) & mask_;
    }
    return {slots_[at].value, false};
  }
  // The value of `key`, default-constructed first when absent.
  Value& operator[](std::uint64_t key) { return tryEmplace(key, Value{}).first; }

  // The value of `key`, or null.
  const Value* find(std::uint64_t key) const {
    if (slots_.empty()) return nullptr;
    for (std::size_t at = home(key);; at = (at + 1) & mask_) {
      if (slots_[at].key == key) return key == kEmptyKey ? nullptr : &slots_[at].value;
      if (slots_[at].key == kEmptyKey) return nullptr;
    }
  }
  bool contains(std::uint64_t key) const { return find(key) != nullptr; }

  // Calls visit(key, value) for every entry, in an order that depends on the keys only (the
  // slots' order: sort where the order matters).
  template <typename Visit>
  void forEach(Visit&& visit) const {
    for (const Slot& slot : slots_)
      if (slot.key != kEmptyKey) visit(slot.key, slot.value);
  }

 private:
  struct Slot {
    std::uint64_t key;
    Value value;
  };
  std::size_t home(std::uint64_t key) const {
    return static_cast<std::size_t>((key * 0x9E3779B97F4A7C15ull) >> shift_);
  }
  void grow() {
    std::vector<Slot> old(std::max<std::size_t>(16, 2 * slots_.size()), Slot{kEmptyKey, Value{}});
    old.swap(slots_);
    mask_ = slots_.size() - 1;
    shift_ = 64 - std::countr_zero(slots_.size());
    size_ = 0;
    for (Slot& slot : old)
      if (slot.key != kEmptyKey) tryEmplace(slot.key, std::move(slot.value));
  }

  std::vector<Slot> slots_;
  std::size_t size_ = 0, mask_ = 0;
  int shift_ = 64;
};

}  // namespace kinvis
