#include "runtime/bricks/volume_sampler.h"

#include <algorithm>
#include <cmath>

#include "base/check.h"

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
    const std::int64_t brick =
        std::min(static_cast<std::int64_t>(std::floor(v / stride)), level.bricks[a] - 1);
    const double local = v - stride * static_cast<double>(brick);  // in [0, b - 1]
    const int i0 = std::min(static_cast<int>(std::floor(local)), brickSize - 2);
    cell.brick[a] = brick;
    cell.i0[a] = i0;
    cell.t[a] = static_cast<float>(local - i0);
  }
  return cell;
}

namespace {

template <typename T>
T lerp(T a, T b, float t) {
  return a * (1 - t) + b * t;
}

// A cell's eight corners as offsets from its first sample, x fastest: computed once for all
// the fields a sample reads.
struct Corners {
  std::size_t first;
  std::size_t offset[8];
};

Corners cornersOf(int b, const BrickCell& c) {
  const auto x = static_cast<std::size_t>(b), xy = x * x;
  return {static_cast<std::size_t>(c.i0[0]) +
              x * (static_cast<std::size_t>(c.i0[1]) + x * static_cast<std::size_t>(c.i0[2])),
          {0, 1, x, x + 1, xy, xy + 1, xy + x, xy + x + 1}};
}

// The trilinear blend of one field at a cell, its samples decoded by `at`: along x, then y,
// then z.
template <typename At>
auto trilinear(At at, const Corners& k, const BrickCell& c) {
  const std::size_t v = k.first;
  const auto x00 = lerp(at(v + k.offset[0]), at(v + k.offset[1]), c.t[0]),
             x10 = lerp(at(v + k.offset[2]), at(v + k.offset[3]), c.t[0]);
  const auto x01 = lerp(at(v + k.offset[4]), at(v + k.offset[5]), c.t[0]),
             x11 = lerp(at(v + k.offset[6]), at(v + k.offset[7]), c.t[0]);
  return lerp(lerp(x00, x10, c.t[1]), lerp(x01, x11, c.t[1]), c.t[2]);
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
  const Corners corners = cornersOf(brickSize, cell);
  VolumeSample s;
  s.scalar = trilinear([&](std::size_t i) { return f.scalar[i]; }, corners, cell);
  s.gradient = trilinear([&](std::size_t i) { return f.gradientAt(i); }, corners, cell);
  s.k1 = trilinear([&](std::size_t i) { return f.k1At(i); }, corners, cell);
  s.k2 = trilinear([&](std::size_t i) { return f.k2At(i); }, corners, cell);
  s.direction = trilinear([&](std::size_t i) { return f.directionAt(i); }, corners, cell);
  s.opacity = trilinear([&](std::size_t i) { return f.opacityAt(i); }, corners, cell);
  return s;
}

VolumeSample sampleBrick(const store::PackedBrick& f, int brickSize, const BrickCell& cell,
                         const TransferFunction* transfer) {
  VolumeSample s = sampleBrick(f, brickSize, cell);
  if (transfer) s.opacity = static_cast<float>(transfer->opacityAt(s.scalar));
  return s;
}

float sampleOpacity(const store::PackedBrick& f, int brickSize, const BrickCell& cell,
                    const TransferFunction* transfer) {
  const Corners corners = cornersOf(brickSize, cell);
  return transfer ? static_cast<float>(transfer->opacityAt(
                        trilinear([&](std::size_t i) { return f.scalar[i]; }, corners, cell)))
                  : trilinear([&](std::size_t i) { return f.opacityAt(i); }, corners, cell);
}

Vec3f sampleGradient(const store::PackedBrick& f, int brickSize, const BrickCell& cell) {
  return trilinear([&](std::size_t i) { return f.gradientAt(i); }, cornersOf(brickSize, cell),
                   cell);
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
