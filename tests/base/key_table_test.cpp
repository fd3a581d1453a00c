#include "base/key_table.h"

#include <cstdint>
#include <map>
#include <random>
#include <vector>

#include <gtest/gtest.h>

namespace kinvis {
namespace {

// Against std::map on random keys drawn from a small range (so that many repeat) and from the
// whole 64-bit range, through growth, clearing and refilling.
TEST(KeyTableTest, AgreesWithAnOrderedMapThroughGrowthAndClearing) {
  std::mt19937_64 random(7);
  KeyTable<std::uint32_t> table;
  for (int round = 0; round < 4; ++round) {
    std::map<std::uint64_t, std::uint32_t> reference;
    table.clear();
    EXPECT_TRUE(table.empty());
    const int inserts = 500 << (2 * round);
    for (int k = 0; k < inserts; ++k) {
      const std::uint64_t key = k % 3 == 0 ? random() % 1000 : random() >> 1;
      const auto value = static_cast<std::uint32_t>(random());
      const auto [slot, inserted] = table.tryEmplace(key, value);
      const auto [it, expectedInserted] = reference.try_emplace(key, value);
      ASSERT_EQ(inserted, expectedInserted);
      ASSERT_EQ(slot, it->second);
      if (k % 5 == 0) {
        ++table[key];
        ++reference[key];
      }
    }
    EXPECT_EQ(table.size(), reference.size());
    for (const auto& [key, value] : reference) {
      const std::uint32_t* found = table.find(key);
      EXPECT_EQ(found ? *found : ~value, value);
    }
    for (int k = 0; k < 1000; ++k) {
      const std::uint64_t key = random();
      EXPECT_EQ(table.contains(key), reference.count(key) == 1);
    }
    std::map<std::uint64_t, std::uint32_t> visited;
    table.forEach([&](std::uint64_t key, std::uint32_t value) { visited.emplace(key, value); });
    EXPECT_EQ(visited, reference);
  }
  EXPECT_FALSE(table.contains(KeyTable<int>::kEmptyKey));
}

TEST(KeyTableTest, AnEmptyTableFindsNothing) {
  const KeyTable<int> table;
  EXPECT_EQ(table.find(0), nullptr);
  EXPECT_EQ(table.find(KeyTable<int>::kEmptyKey), nullptr);
  EXPECT_EQ(table.size(), 0u);
}

}  // namespace
}  // namespace kinvis
