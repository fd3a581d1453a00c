// Counter-based random numbers: a value is a pure function of (seed, stream, counter), so
// parallel loops give the same result on any number of threads and `--seed` reproduces a run.
#pragma once

#include <cstdint>

namespace kinvis {

// SplitMix64's finaliser (Steele, Lea, Flood 2014): a bijective 64-bit mix.
constexpr std::uint64_t mix64(std::uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}

class CounterRandom {
 public:
  constexpr CounterRandom(std::uint64_t seed, std::uint64_t stream, std::uint64_t counter)
      : state_(mix64(mix64(seed ^ 0xA0761D6478BD642Full) ^ stream) ^ mix64(counter)) {}
  constexpr std::uint64_t next() { return mix64(state_++); }
  // Uniform in [0, 1).
  constexpr float uniform() { return static_cast<float>(next() >> 40) * 0x1.0p-24f; }
  constexpr float uniform(float lo, float hi) { return lo + (hi - lo) * uniform(); }

 private:
  std::uint64_t state_;
};

}  // namespace kinvis
