// The messages the mesh readers' own checks (mesh_reader.cpp, ply_layout.cpp) give a file
// whose declared counts cannot be right, shared so that every format says it the same way.
#pragma once

#include <charconv>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

#include "base/error.h"

namespace kinvis::mesh_input {

inline constexpr const char* kTruncatedHint =
    "the file looks truncated or corrupt; re-export or re-download it";

[[noreturn]] inline void throwTooLarge(const std::string& where, std::uint64_t count,
                                       const char* what) {
  throw InputError(
      "declares " + std::to_string(count) + " " + what + ", more than the 2^31 " + "kinvis reads",
      where, "the count is corrupt, or the mesh must be split or decimated");
}

[[noreturn]] inline void throwTruncated(const std::string& where, const std::string& declared,
                                        std::uint64_t needed, std::uint64_t available) {
  throw InputError("truncated: the header declares " + declared + ", which need at least " +
                       std::to_string(needed) + " bytes, but only " + std::to_string(available) +
                       " follow it",
                   where, kTruncatedHint);
}

// A decimal count, all of the token; empty when there is none or it does not fit 64 bits.
inline std::optional<std::uint64_t> parseCount(std::optional<std::string_view> token) {
  if (!token) return std::nullopt;
  std::uint64_t value = 0;
  const auto [end, error] = std::from_chars(token->data(), token->data() + token->size(), value);
  if (error != std::errc() || end != token->data() + token->size()) return std::nullopt;
  return value;
}

}  // namespace kinvis::mesh_input
