#include "runtime/particles/neighbor_sums.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <utility>
#include <vector>

#include <tbb/blocked_range.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>

#include "base/check.h"
#include "base/target_clones.h"

namespace kinvis {
namespace {

// Candidates are padded to a multiple of kLanes with entries far away, and each accumulator
// keeps kLanes partial sums, added up in a fixed order at the end: the loop then vectorises
// without reordering a floating-point sum (which -ffp-contract=off and no -ffast-math forbid),
// and the result is the same on every run, thread count and instruction set (sixteen lanes are
// one AVX-512 register, two AVX2 ones or four SSE ones).
constexpr std::size_t kLanes = 16;
constexpr float kFarAway = 1e18f;  // its squared distance stays finite in float

// One cell's neighbourhood as a structure of arrays; `size` entries are valid. The arrays keep
// kLanes entries of slack past the padded size, for the block copies of gatherCandidates, and
// only grow, so a chunk allocates a few times, not once per cell.
struct Candidates {
  std::vector<float> x, y, z, vx, vy, vz;
  std::size_t size = 0;
  void reserve(std::size_t n) {
    if (x.size() >= n + kLanes) return;
    for (auto* v : {&x, &y, &z, &vx, &vy, &vz}) v->resize(2 * n + kLanes);
  }
};

struct Sums {
  float fx = 0, fy = 0, fz = 0, flockWeight = 0;
  float rx = 0, ry = 0, rz = 0, density = 0;
};

// The six arrays a candidate is read from, in grid order, `size` entries each, and the slot of
// each grid-order entry, where its outputs go.
struct CandidateSource {
  const float* x;
  const float* y;
  const float* z;
  const float* vx;
  const float* vy;
  const float* vz;
  const std::uint32_t* slot;
  std::size_t size;
};

// Copies the entries of `ranges` into the candidate arrays, padded to a multiple of kLanes
// with entries far away. Ranges hold a few dozen entries, too few for memcpy's set-up to pay:
// they are copied in whole blocks of kLanes (fixed-size copies the compiler turns into vector
// moves), the last block of a range running past it into entries the next range or the
// padding overwrites; only a block that would read past the source's end is copied one entry
// at a time.
[[gnu::always_inline]] inline void gatherCandidates(
    const CandidateSource& source, std::span<const std::pair<std::uint32_t, std::uint32_t>> ranges,
    Candidates& c) {
  std::size_t total = 0;
  for (const auto& [begin, end] : ranges) total += end - begin;
  const std::size_t padded = (total + kLanes - 1) / kLanes * kLanes;
  c.reserve(padded);
  const float* from[6] = {source.x, source.y, source.z, source.vx, source.vy, source.vz};
  float* to[6] = {c.x.data(), c.y.data(), c.z.data(), c.vx.data(), c.vy.data(), c.vz.data()};
  std::size_t at = 0;
  for (const auto& [begin, end] : ranges) {
    std::size_t k = begin;
    for (; k < end && k + kLanes <= source.size; k += kLanes, at += kLanes)
      for (int a = 0; a < 6; ++a) std::memcpy(to[a] + at, from[a] + k, kLanes * sizeof(float));
    for (; k < end; ++k, ++at)
      for (int a = 0; a < 6; ++a) to[a][at] = from[a][k];
    at -= k - end;  // the overrun of the last block
  }
  for (; at < padded; ++at) {
    c.x[at] = c.y[at] = c.z[at] = kFarAway;
    c.vx[at] = c.vy[at] = c.vz[at] = 0;
  }
  c.size = padded;
}

// Sixteen floats as one value: a single AVX-512 register, two AVX2 or four SSE ones. The
// helpers taking and returning them are local and always inlined, so the warning that passing
// them by value has no fixed ABI without AVX-512 does not apply (GCC gives it at the end of
// the file, so it is off for the whole file).
#pragma GCC diagnostic ignored "-Wpsabi"
using Lanes = float __attribute__((vector_size(kLanes * sizeof(float))));
using LaneIndices = std::int32_t __attribute__((vector_size(kLanes * sizeof(std::int32_t))));
static_assert(sizeof(Lanes) == kLanes * sizeof(float));

[[gnu::always_inline]] inline Lanes asLanes(const float* a) {
  Lanes v;
  std::memcpy(&v, a, sizeof v);
  return v;
}

// Lanes [8p, 8p + 8) of x + y for shuffles (a, b) that pick matching halves, quarters... of
// two vectors: one step of a pairwise reduction applied to several sums at once.
[[gnu::always_inline]] inline Lanes addPicked(Lanes a, Lanes b, LaneIndices first,
                                              LaneIndices second) {
  return __builtin_shuffle(a, b, first) + __builtin_shuffle(a, b, second);
}

// The sums of the sixteen lanes of each of s[0..8), in lanes 0..7 of the result, each added
// halves onto halves: s[l] += s[l + 8], then s[l] += s[l + 4], s[l] += s[l + 2], s[0] += s[1].
// A fixed order, the same on every instruction set; the eight sums are reduced together, a
// few shuffles and adds per step, instead of one at a time through memory.
[[gnu::always_inline]] inline Lanes sumEachOfEight(const Lanes s[8]) {
  static_assert(kLanes == 16);
  // Halves: lanes [0, 8) of the result from the first vector, [8, 16) from the second.
  const LaneIndices lowHalves = {0, 1, 2, 3, 4, 5, 6, 7, 16, 17, 18, 19, 20, 21, 22, 23};
  const LaneIndices highHalves = lowHalves + 8;
  Lanes h[4];
  for (int i = 0; i < 4; ++i) h[i] = addPicked(s[2 * i], s[2 * i + 1], lowHalves, highHalves);
  // Quarters: h[i] holds two sums as 8 partials each; keep 4 partials of each of four sums.
  const LaneIndices lowQuarters = {0, 1, 2, 3, 8, 9, 10, 11, 16, 17, 18, 19, 24, 25, 26, 27};
  const LaneIndices highQuarters = lowQuarters + 4;
  const Lanes q0 = addPicked(h[0], h[1], lowQuarters, highQuarters);
  const Lanes q1 = addPicked(h[2], h[3], lowQuarters, highQuarters);
  // Eighths: two partials of each of the eight sums.
  const LaneIndices lowPairs = {0, 1, 4, 5, 8, 9, 12, 13, 16, 17, 20, 21, 24, 25, 28, 29};
  const LaneIndices highPairs = lowPairs + 2;
  const Lanes pairs = addPicked(q0, q1, lowPairs, highPairs);
  // The last step: even lanes plus odd lanes.
  const LaneIndices even = {0, 2, 4, 6, 8, 10, 12, 14, 0, 2, 4, 6, 8, 10, 12, 14};
  return addPicked(pairs, pairs, even, even + 1);
}

struct SumParams {
  float r2, inverseR, h2, minD2, densityScale;
};

// Branch-free so that GCC vectorises it; a candidate outside the radius contributes zero
// through selects. The particle itself is among the candidates: at distance 0 it adds exactly
// 1 to the density and the flock weight and its own velocity to the flock sum (and nothing to
// the repulsion), which the caller takes off again, cheaper than testing every candidate.
[[gnu::always_inline]] inline Sums sumOver(const Candidates& c, Vec3f p, const SumParams& params) {
  const float r2 = params.r2, inverseR = params.inverseR, h2 = params.h2, minD2 = params.minD2;
  float density[kLanes] = {}, fx[kLanes] = {}, fy[kLanes] = {}, fz[kLanes] = {};
  float weight[kLanes] = {}, rx[kLanes] = {}, ry[kLanes] = {}, rz[kLanes] = {};
  const std::size_t n = c.size;
  const float inverseR2 = inverseR * inverseR;
  const float* x = c.x.data();
  const float* y = c.y.data();
  const float* z = c.z.data();
  const float* vx = c.vx.data();
  const float* vy = c.vy.data();
  const float* vz = c.vz.data();
  for (std::size_t base = 0; base < n; base += kLanes) {
    for (std::size_t l = 0; l < kLanes; ++l) {
      const std::size_t m = base + l;
      const float dx = p.x - x[m], dy = p.y - y[m], dz = p.z - z[m];
      const float d2 = dx * dx + dy * dy + dz * dz;
      const bool inside = d2 <= r2;
      const float kernel = 1 - d2 * inverseR2;
      density[l] += inside ? kernel * kernel : 0.0f;
      const float d = std::sqrt(d2);
      const float falloff = 1 - d * inverseR;
      const float w = inside ? falloff * falloff : 0.0f;
      fx[l] += w * vx[m];
      fy[l] += w * vy[m];
      fz[l] += w * vz[m];
      weight[l] += w;
      // Inverse square along the unit offset: offset · h² / d³.
      const float push = inside & (d2 > minD2) ? h2 / (d2 * d) : 0.0f;
      rx[l] += push * dx;
      ry[l] += push * dy;
      rz[l] += push * dz;
    }
  }
  const Lanes lanes[8] = {asLanes(fx), asLanes(fy), asLanes(fz), asLanes(weight),
                          asLanes(rx), asLanes(ry), asLanes(rz), asLanes(density)};
  const Lanes sum = sumEachOfEight(lanes);
  return {sum[0], sum[1], sum[2], sum[3], sum[4], sum[5], sum[6], sum[7]};
}

// The sums of the grid-order entries [first, last), which share one cell and so the candidate
// `ranges`. One function, cloned per instruction set, so that the copies and the sums both
// use the widest registers.
KINVIS_CLONE_FOR_AVX512 void sumCell(
    const CandidateSource& source, std::span<const std::pair<std::uint32_t, std::uint32_t>> ranges,
    std::size_t first, std::size_t last, const SumParams& params, Candidates& candidates,
    const NeighborSumOutputs& out) {
  gatherCandidates(source, ranges, candidates);
  for (std::size_t q = first; q < last; ++q) {
    const Sums s = sumOver(candidates, {source.x[q], source.y[q], source.z[q]}, params);
    // Take the particle's own contribution off (see sumOver).
    const Vec3f own{source.vx[q], source.vy[q], source.vz[q]};
    const float weight = s.flockWeight - 1;
    const std::uint32_t i = source.slot[q];
    out.flockVelocity[i] = weight > 1e-3f ? (Vec3f{s.fx, s.fy, s.fz} - own) / weight : Vec3f{};
    out.repulsion[i] = {s.rx, s.ry, s.rz};
    out.density[i] = std::max(s.density - 1, 0.0f) * params.densityScale;
  }
}

}  // namespace

struct NeighborSums::Scratch {
  std::vector<float> vx, vy, vz;
  tbb::enumerable_thread_specific<Candidates> candidates;
};

NeighborSums::NeighborSums() : scratch_(std::make_unique<Scratch>()) {}
NeighborSums::~NeighborSums() = default;

void NeighborSums::compute(const NeighborGrid& grid, std::span<const Vec3f> velocity,
                           const NeighborSumParams& params, const NeighborSumOutputs& out) {
  const std::size_t n = grid.size();
  KINVIS_CHECK_EQ(velocity.size(), n);
  KINVIS_CHECK(out.flockVelocity.size() == n && out.repulsion.size() == n &&
               out.density.size() == n);
  Scratch& scratch = *scratch_;
  scratch.vx.resize(n);
  scratch.vy.resize(n);
  scratch.vz.resize(n);
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 8192), [&](const auto& range) {
    for (std::size_t k = range.begin(); k < range.end(); ++k) {
      const Vec3f v = velocity[grid.particleAt(static_cast<std::uint32_t>(k))];
      scratch.vx[k] = v.x;
      scratch.vy[k] = v.y;
      scratch.vz[k] = v.z;
    }
  });
  const float h2 = params.spacing * params.spacing;
  const SumParams sumParams{params.radius * params.radius, 1.0f / params.radius, h2, 1e-6f * h2,
                            params.densityScale};
  const CandidateSource source{
      grid.sortedX().data(), grid.sortedY().data(), grid.sortedZ().data(),     scratch.vx.data(),
      scratch.vy.data(),     scratch.vz.data(),     grid.sortedSlots().data(), n};
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 1024), [&](const auto& range) {
    Candidates& candidates = scratch.candidates.local();
    // A neighbourhood is at most its 27 cells as ranges of their own (rows merge into fewer).
    std::pair<std::uint32_t, std::uint32_t> ranges[27];
    std::size_t k = range.begin();
    while (k < range.end()) {
      // A run of entries of one cell shares the 27-cell neighbourhood.
      const std::uint64_t cell = grid.sortedCell(static_cast<std::uint32_t>(k));
      std::size_t runEnd = k + 1;
      while (runEnd < range.end() && grid.sortedCell(static_cast<std::uint32_t>(runEnd)) == cell)
        ++runEnd;
      std::size_t count = 0;
      grid.forEachCandidate(grid.sortedPosition(static_cast<std::uint32_t>(k)),
                            [&](std::uint32_t begin, std::uint32_t end) {
                              KINVIS_DCHECK(count < std::size(ranges));
                              ranges[count++] = {begin, end};
                            });
      sumCell(source, {ranges, count}, k, runEnd, sumParams, candidates, out);
      k = runEnd;
    }
  });
}

}  // namespace kinvis
