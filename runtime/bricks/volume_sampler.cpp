#include "runtime/bricks/volume_sampler.h"

#include <algorithm>
#include <cmath>
#include <cstring>

#include "base/check.h"
#include "formats/brick_codec.h"

namespace kinvis {

std::optional<BrickCell> locateInLevel(const store::LevelGeometry& level, int brickSize,
                                       Vec3d world, bool clamp) {
  const double stride = brickSize - 1;
  BrickCell cell;
  for (int a = 0; a < 3; ++a) {
    double v = (world[a] - level.origin[a]) / level.spacing[a];
    const auto last = static_cast<double>(level.dims[a] - 1);
    if (clamp) v = std::clamp(v, 0.0, last);
    if (!(v >= 0 && v <= last)) return std::nullopt;  // also NaN
    // v >= 0, so truncation is floor (and needs no libm call).
    const std::int64_t brick = std::min(static_cast<std::int64_t>(v / stride), level.bricks[a] - 1);
    // In [0, b - 1] but for rounding: v / stride may round up to the next brick's first
    // sample when v lies an ulp below it, which leaves `local` a hair below zero.
    const double local = v - stride * static_cast<double>(brick);
    const int i0 = std::clamp(static_cast<int>(local), 0, brickSize - 2);
    cell.brick[a] = brick;
    cell.i0[a] = i0;
    cell.t[a] = static_cast<float>(local - i0);
  }
  return cell;
}

BrickKeyLocator::BrickKeyLocator(const store::LevelGeometry& level, int brickSize)
    : level_(&level), brickSize_(brickSize) {
  stride_ = static_cast<float>(brickSize - 1);
  inverseStride_ = 1 / stride_;
  // What float rounding can move a voxel coordinate by, with room to spare: a few ulps of the
  // largest coordinate and of the largest world position in the level's box, in voxels.
  double largest = 0;
  for (int a = 0; a < 3; ++a) {
    origin_[a] = static_cast<float>(level.origin[a]);
    inverseSpacing_[a] = static_cast<float>(1 / level.spacing[a]);
    last_[a] = static_cast<float>(level.dims[a] - 1);
    bricks_[a] = level.bricks[a];
    const double far =
        std::abs(level.origin[a]) + std::abs(level.spacing[a]) * static_cast<double>(level.dims[a]);
    largest = std::max({largest, far / level.spacing[a], static_cast<double>(level.dims[a])});
  }
  margin_ = static_cast<float>(64 * 0x1p-24 * largest + 1e-3);
  const std::int64_t keys = bricks_[0] * bricks_[1] * bricks_[2];
  keysFit32_ = keys > 0 && keys < (std::int64_t{1} << 31);
  for (int a = 0; a < 3; ++a)
    lastBrick_[a] = static_cast<std::int32_t>(std::min<std::int64_t>(bricks_[a], 1 << 30) - 1);
}

void BrickKeyLocator::keysOf(std::span<const Vec3f> world, bool clamp,
                             std::span<std::uint64_t> out) const {
  KINVIS_CHECK_EQ(world.size(), out.size());
  if (!keysFit32_) {
    for (std::size_t i = 0; i < world.size(); ++i) out[i] = keyOf(world[i], clamp);
    return;
  }
  // keyOf's fast path without its early returns, so that the loop vectorises: a lane whose
  // position keyOf would hand to locateInLevel is marked and done so afterwards. Within the
  // margins v lies in [0, last], so the clamped v is v, and its brick number, below 2^30, is
  // the same in 32 bits; the clamp only keeps the conversion defined for the marked lanes.
  constexpr std::size_t kBlock = 256;
  float coordinates[3][kBlock];
  std::int32_t keys[kBlock], fast[kBlock];
  const std::int32_t bricksX = static_cast<std::int32_t>(bricks_[0]);
  const std::int32_t bricksY = static_cast<std::int32_t>(bricks_[1]);
  for (std::size_t begin = 0; begin < world.size(); begin += kBlock) {
    const std::size_t count = std::min(kBlock, world.size() - begin);
    const Vec3f* w = world.data() + begin;
    for (std::size_t j = 0; j < count; ++j) {
      coordinates[0][j] = w[j].x;
      coordinates[1][j] = w[j].y;
      coordinates[2][j] = w[j].z;
    }
    for (std::size_t j = 0; j < count; ++j) {
      keys[j] = 0;
      fast[j] = 1;
    }
    // Axis by axis (z first, for the key's order): its brick number and whether keyOf's fast
    // path takes it, as selects and masks.
    for (int a = 2; a >= 0; --a) {
      const float origin = origin_[a], inverseSpacing = inverseSpacing_[a], last = last_[a];
      const float high = last - margin_, low = margin_, inner = stride_ - margin_;
      const float stride = stride_, inverseStride = inverseStride_;
      const std::int32_t lastBrick = lastBrick_[a];
      const std::int32_t scale = a == 2 ? 0 : (a == 1 ? bricksY : bricksX);
      const float* c = coordinates[a];
      for (std::size_t j = 0; j < count; ++j) {
        const float v = (c[j] - origin) * inverseSpacing;
        const float clamped = std::min(std::max(0.0f, v), last);
        const std::int32_t k =
            std::min(static_cast<std::int32_t>(clamped * inverseStride), lastBrick);
        const float within = v - static_cast<float>(k) * stride;
        const bool ok =
            (v >= low) & (v <= high) & (within >= low) & ((k >= lastBrick) | (within <= inner));
        fast[j] &= static_cast<std::int32_t>(ok);
        keys[j] = keys[j] * scale + k;
      }
    }
    for (std::size_t j = 0; j < count; ++j)
      out[begin + j] = fast[j] ? static_cast<std::uint64_t>(keys[j]) : exactKey(w[j], clamp);
  }
}

std::uint64_t BrickKeyLocator::exactKey(Vec3f world, bool clamp) const {
  const auto cell = locateInLevel(*level_, brickSize_, {world.x, world.y, world.z}, clamp);
  return cell ? store::brickKey(cell->brick, level_->bricks) : kNoBrickKey;
}

namespace {

// A cell's eight corners as offsets from its first sample, x fastest, and their trilinear
// weights: each field is then one weighted sum over the same eight samples.
struct Corners {
  std::size_t first;
  std::size_t offset[8];
  float weight[8];
};

Corners cornersOf(int b, const BrickCell& c) {
  const auto x = static_cast<std::size_t>(b), xy = x * x;
  const float x1 = c.t[0], x0 = 1 - x1, y1 = c.t[1], y0 = 1 - y1, z1 = c.t[2], z0 = 1 - z1;
  const float w00 = y0 * z0, w10 = y1 * z0, w01 = y0 * z1, w11 = y1 * z1;
  return {static_cast<std::size_t>(c.i0[0]) +
              x * (static_cast<std::size_t>(c.i0[1]) + x * static_cast<std::size_t>(c.i0[2])),
          {0, 1, x, x + 1, xy, xy + 1, xy + x, xy + x + 1},
          {x0 * w00, x1 * w00, x0 * w10, x1 * w10, x0 * w01, x1 * w01, x0 * w11, x1 * w11}};
}

// binary16 to float: with the F16C instruction in the functions compiled for it (the cast then
// becomes vcvtph2ps), by bit arithmetic otherwise; both exact, so both give the same floats.
// Clang 14 (the fuzz preset) has no _Float16 on x86-64 and would call a runtime it lacks.
#if defined(__clang__) || defined(__SANITIZE_THREAD__)
constexpr bool kHaveF16cPath = false;
#else
constexpr bool kHaveF16cPath = true;
#endif
template <bool kF16c>
inline float halfToFloatFor(std::uint16_t bits) {
#if !defined(__clang__) && !defined(__SANITIZE_THREAD__)
  if constexpr (kF16c) {
    _Float16 half;
    std::memcpy(&half, &bits, sizeof half);
    return static_cast<float>(half);
  }
#endif
  return store::halfToFloatInline(bits);
}

bool useF16cPath() {
  static const bool use = kHaveF16cPath && store::cpuHasF16c() && __builtin_cpu_supports("avx2");
  return use;
}

// Every field at a cell: one pass over its eight samples (each PackedSample holds them all),
// each field the weighted sum of its stored values, scaled to its units once at the end.
template <bool kF16c>
inline VolumeSample sampleCell(const store::PackedBrick& f, int brickSize, const BrickCell& cell,
                               const TransferFunction* transfer) {
  const Corners k = cornersOf(brickSize, cell);
  float scalar = 0, opacity = 0, k1 = 0, k2 = 0;
  float g[3] = {0, 0, 0}, d[3] = {0, 0, 0};
  for (int corner = 0; corner < 8; ++corner) {
    const store::PackedSample& s = f.samples[k.first + k.offset[corner]];
    const float w = k.weight[corner];
    scalar += w * s.scalar();
    for (int a = 0; a < 3; ++a) {
      g[a] += w * static_cast<float>(s.gradient[a]);
      d[a] += w * static_cast<float>(s.direction[a]);
    }
    k1 += w * halfToFloatFor<kF16c>(s.curvature[0]);
    k2 += w * halfToFloatFor<kF16c>(s.curvature[1]);
    opacity += w * static_cast<float>(s.opacity);
  }
  VolumeSample out;
  out.scalar = scalar;
  out.gradient = Vec3f{g[0], g[1], g[2]} * f.gradientStep;
  out.k1 = k1 * f.curvatureInverse;
  out.k2 = k2 * f.curvatureInverse;
  out.direction = Vec3f{d[0], d[1], d[2]} * (1 / 127.0f);
  out.opacity = transfer ? static_cast<float>(transfer->opacityAt(scalar)) : opacity * (1 / 255.0f);
  return out;
}

// Fetches the cache lines of a cell's eight samples: per row of two (x, x + 1) its first and
// last byte, which may lie in two lines. Always inlined: GCC 12 finds such a function free of
// side effects and drops its calls, prefetches and all.
[[gnu::always_inline]] inline void prefetchCell(const store::PackedBrick& f, int brickSize,
                                                const BrickCell& cell) {
  const Corners k = cornersOf(brickSize, cell);
  const store::PackedSample* first = f.samples.data() + k.first;
  for (int corner = 0; corner < 8; corner += 2) {
    const char* row = reinterpret_cast<const char*>(first + k.offset[corner]);
    __builtin_prefetch(row);
    __builtin_prefetch(row + 2 * sizeof(store::PackedSample) - 1);
  }
}

// Cells this far ahead have their samples' lines fetched while a cell is summed: each cell's
// six or so lines are in memory no other particle near it reads, so without it the loop waits
// on memory cell by cell (benchmarks/README.md: 178 -> 49 ns a sample on a 1024³ store).
constexpr std::size_t kPrefetchAhead = 8;

// out[i] = sample(i) for the cells of stored bricks, an empty sample elsewhere.
template <typename Sample>
inline void sampleEach(std::span<const store::PackedBrick* const> fields,
                       std::span<const BrickCell> cells, int brickSize, std::span<VolumeSample> out,
                       Sample sample) {
  for (std::size_t i = 0; i < fields.size(); ++i) {
    const std::size_t ahead = i + kPrefetchAhead;
    if (ahead < fields.size() && fields[ahead])
      prefetchCell(*fields[ahead], brickSize, cells[ahead]);
    out[i] = fields[i] ? sample(i) : VolumeSample{};
  }
}

__attribute__((target("avx2,f16c"))) void sampleCellsF16c(
    std::span<const store::PackedBrick* const> fields, std::span<const BrickCell> cells,
    int brickSize, const TransferFunction* transfer, std::span<VolumeSample> out) {
  sampleEach(fields, cells, brickSize, out, [&](std::size_t i) {
    return sampleCell<true>(*fields[i], brickSize, cells[i], transfer);
  });
}

void sampleCellsPlain(std::span<const store::PackedBrick* const> fields,
                      std::span<const BrickCell> cells, int brickSize,
                      const TransferFunction* transfer, std::span<VolumeSample> out) {
  sampleEach(fields, cells, brickSize, out, [&](std::size_t i) {
    return sampleCell<false>(*fields[i], brickSize, cells[i], transfer);
  });
}

VolumeSample emptyAt(int level) {
  VolumeSample s;
  s.level = level;
  s.empty = true;
  return s;
}

VolumeSample fromBrick(const store::PackedBrick& fields, int brickSize, const BrickCell& cell,
                       int level, const TransferFunction* transfer) {
  VolumeSample s = sampleBrick(fields, brickSize, cell, transfer);
  s.level = level;
  return s;
}

}  // namespace

VolumeSample sampleBrick(const store::PackedBrick& f, int brickSize, const BrickCell& cell) {
  return sampleBrick(f, brickSize, cell, nullptr);
}

VolumeSample sampleBrick(const store::PackedBrick& f, int brickSize, const BrickCell& cell,
                         const TransferFunction* transfer) {
  VolumeSample s;
  const store::PackedBrick* const fields[] = {&f};
  sampleBricks(fields, {&cell, 1}, brickSize, transfer, {&s, 1});
  return s;
}

void sampleBricks(std::span<const store::PackedBrick* const> fields,
                  std::span<const BrickCell> cells, int brickSize, const TransferFunction* transfer,
                  std::span<VolumeSample> out) {
  KINVIS_CHECK(cells.size() == fields.size() && out.size() == fields.size());
  if (useF16cPath())
    sampleCellsF16c(fields, cells, brickSize, transfer, out);
  else
    sampleCellsPlain(fields, cells, brickSize, transfer, out);
}

void sampleBricksWithoutF16c(std::span<const store::PackedBrick* const> fields,
                             std::span<const BrickCell> cells, int brickSize,
                             const TransferFunction* transfer, std::span<VolumeSample> out) {
  KINVIS_CHECK(cells.size() == fields.size() && out.size() == fields.size());
  sampleCellsPlain(fields, cells, brickSize, transfer, out);
}

float sampleOpacity(const store::PackedBrick& f, int brickSize, const BrickCell& cell,
                    const TransferFunction* transfer) {
  const Corners k = cornersOf(brickSize, cell);
  float sum = 0;
  for (int corner = 0; corner < 8; ++corner) {
    const store::PackedSample& s = f.samples[k.first + k.offset[corner]];
    sum += k.weight[corner] * (transfer ? s.scalar() : static_cast<float>(s.opacity));
  }
  return transfer ? static_cast<float>(transfer->opacityAt(sum)) : sum * (1 / 255.0f);
}

Vec3f sampleGradient(const store::PackedBrick& f, int brickSize, const BrickCell& cell) {
  const Corners k = cornersOf(brickSize, cell);
  float g[3] = {0, 0, 0};
  for (int corner = 0; corner < 8; ++corner) {
    const store::PackedSample& s = f.samples[k.first + k.offset[corner]];
    for (int a = 0; a < 3; ++a) g[a] += k.weight[corner] * static_cast<float>(s.gradient[a]);
  }
  return Vec3f{g[0], g[1], g[2]} * f.gradientStep;
}

VolumeSampler::VolumeSampler(BrickCache& cache) : cache_(cache), meta_(cache.metadata()) {}

VolumeSample VolumeSampler::sample(Vec3d world, int finest, bool request) {
  const int levels = static_cast<int>(meta_.levels.size());
  KINVIS_CHECK(finest >= 0 && finest < levels);
  for (int level = finest; level < levels; ++level) {
    const auto cell = locateInLevel(meta_.levels[static_cast<std::size_t>(level)], meta_.brickSize,
                                    world, level != finest);
    if (!cell) return {};
    if (!cache_.stored(level, cell->brick)) return emptyAt(level);
    // Without requesting, the bricks are only looked at (BrickCache::peek): neither counted as
    // hits or misses nor marked used, as the caller chose its bricks by other means.
    if (const auto fields =
            request ? cache_.find(level, cell->brick) : cache_.peek(level, cell->brick))
      return fromBrick(*fields, meta_.brickSize, *cell, level, cache_.transferFunction());
    if (request) cache_.request(level, cell->brick);
  }
  return {};
}

VolumeSample VolumeSampler::sampleLoaded(Vec3d world, int level) {
  KINVIS_CHECK(level >= 0 && level < static_cast<int>(meta_.levels.size()));
  const auto cell =
      locateInLevel(meta_.levels[static_cast<std::size_t>(level)], meta_.brickSize, world, false);
  if (!cell) return {};
  if (!cache_.stored(level, cell->brick)) return emptyAt(level);
  const auto fields = cache_.get(level, cell->brick);
  return fields ? fromBrick(*fields, meta_.brickSize, *cell, level, cache_.transferFunction())
                : VolumeSample{};
}

}  // namespace kinvis
