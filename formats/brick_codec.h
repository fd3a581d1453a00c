// Encoding of brick fields into the store's chunks and back (formats/STORE.md, "Encodings").
// Pure functions, safe to call from many threads at once: preprocessing encodes bricks in
// TBB workers, readers decode them in theirs.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include "formats/store.h"

namespace kinvis::store {

// Quantises and compresses every field of `fields` (brickSize^3 samples each) and fills the
// index record (min/max scalar, max opacity, gradient scale, byte sizes, CRCs).
EncodedBrick encodeBrick(const BrickFields& fields, Index3 brick, const StoreMetadata& meta,
                         int level);

// Rounds half away from zero, exactly as lround does, without the libm call. x - trunc(x) is
// exact in float for |x| < 2^23, so the comparison with 1/2 is too (adding 0.5f first is not:
// 0.49999997f + 0.5f rounds up to 1).
inline std::int32_t roundHalfAwayFromZero(float value) {
  const auto truncated = static_cast<std::int32_t>(value);
  const float fraction = value - static_cast<float>(truncated);
  return truncated + static_cast<std::int32_t>(fraction >= 0.5f) -
         static_cast<std::int32_t>(fraction <= -0.5f);
}

// True when a brick's opacity is zero everywhere after quantisation, so it is not stored.
bool brickIsEmpty(std::span<const float> opacity);
std::uint8_t quantizeOpacity(float opacity);

// Decompresses one field's chunk and converts it to floats in `fields`. Returns kCorrupt when
// the chunk is not a valid Blosc buffer of the expected size.
ChunkStatus decodeField(Field field, std::span<const unsigned char> chunk,
                        const BrickRecord& record, const StoreMetadata& meta, int level,
                        BrickFields& fields);

// A brick's five chunks (in kAllFields order) into a PackedBrick, keeping the stored encodings
// (the scalar decoded to float as above): decompressed, then interleaved in one pass. Returns
// kCorrupt when a chunk is not a valid Blosc buffer of the expected size.
ChunkStatus decodePackedBrick(std::span<const std::vector<unsigned char>, kFieldCount> chunks,
                              const BrickRecord& record, const StoreMetadata& meta, int level,
                              PackedBrick& packed);

// Every sample of a packed brick decoded: equal to what the BrickFields decoding gives.
BrickFields unpack(const PackedBrick& packed);

std::uint32_t crc32Of(std::span<const unsigned char> bytes);

// Blosc with the store's settings; `typeSize` is the shuffle element size.
std::vector<unsigned char> bloscCompress(std::span<const unsigned char> raw, std::size_t typeSize,
                                         const Compression& compression);
// Returns false when `compressed` is not a Blosc buffer of exactly `expectedBytes` bytes.
bool bloscDecompress(std::span<const unsigned char> compressed, std::size_t expectedBytes,
                     std::vector<unsigned char>& raw);

// IEEE 754 binary16 conversion (round to nearest even).
std::uint16_t floatToHalf(float value);
float halfToFloat(std::uint16_t bits);
// Whether the CPU has F16C (and AVX), the half <-> float conversions in hardware.
bool cpuHasF16c();
// halfToFloat of every element, with F16C where the CPU has it (the same floats).
void halvesToFloats(std::span<const std::uint16_t> in, std::span<float> out);

}  // namespace kinvis::store
