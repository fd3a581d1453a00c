#include "tests/support/volume_bytes.h"

#include <zlib.h>

#include <algorithm>
#include <bit>
#include <cstring>
#include <exception>
#include <random>
#include <thread>

#include "base/error.h"

namespace kinvis::testing {
namespace {

// Value number `i` of sampleValues. The integer types step through their range by a stride
// prime to its size; the 32-bit ones alternate small values with ones far beyond 2^24, which
// float still holds exactly because they are multiples of 2^20.
double sampleValue(ScalarType type, std::int64_t i) {
  const double multipleOf2To20 = static_cast<double>(i % 1000) * 1048576.0;
  switch (type) {
    case ScalarType::kU8:
      return static_cast<double>((i * 37 + 5) % 256);
    case ScalarType::kI8:
      return static_cast<double>((i * 37 + 5) % 256 - 128);
    case ScalarType::kU16:
      return static_cast<double>((i * 1237 + 11) % 65536);
    case ScalarType::kI16:
      return static_cast<double>((i * 1237 + 11) % 65536 - 32768);
    case ScalarType::kU32:
      return i % 2 ? static_cast<double>(i) : 2147483648.0 + multipleOf2To20;
    case ScalarType::kI32:
      return i % 2 ? static_cast<double>(-i) : -1073741824.0 + multipleOf2To20;
    case ScalarType::kF32:
      return static_cast<double>(i - 30) * 0.375;
    case ScalarType::kF64:
      return static_cast<double>(i - 30) * 0.0625;
  }
  return 0.0;
}

template <typename T>
void appendVoxels(const std::vector<double>& values, bool swap, std::string& out) {
  for (double value : values) {
    const T typed = static_cast<T>(value);
    unsigned char bytes[sizeof(T)];
    std::memcpy(bytes, &typed, sizeof(T));
    if (swap) std::reverse(bytes, bytes + sizeof(T));
    out.append(reinterpret_cast<const char*>(bytes), sizeof(T));
  }
}

// A deflate stream with the wrapper `windowBits` selects (MAX_WBITS: zlib, + 16: gzip).
std::string deflateBytes(const std::string& bytes, int windowBits) {
  z_stream stream = {};
  EXPECT_EQ(deflateInit2(&stream, Z_BEST_SPEED, Z_DEFLATED, windowBits, 8, Z_DEFAULT_STRATEGY),
            Z_OK);
  std::string out(deflateBound(&stream, bytes.size()) + 64, '\0');
  stream.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(bytes.data()));
  stream.avail_in = static_cast<uInt>(bytes.size());
  stream.next_out = reinterpret_cast<Bytef*>(out.data());
  stream.avail_out = static_cast<uInt>(out.size());
  EXPECT_EQ(deflate(&stream, Z_FINISH), Z_STREAM_END);
  out.resize(stream.total_out);
  deflateEnd(&stream);
  return out;
}

}  // namespace

std::vector<double> sampleValues(ScalarType type, std::int64_t count) {
  std::vector<double> values;
  values.reserve(static_cast<std::size_t>(count));
  for (std::int64_t i = 0; i < count; ++i) values.push_back(sampleValue(type, i));
  return values;
}

std::string encodeVoxels(const std::vector<double>& values, ScalarType type, Endian endian) {
  const bool swap = (endian == Endian::kLittle) != (std::endian::native == std::endian::little);
  std::string out;
  switch (type) {
    case ScalarType::kU8:
      appendVoxels<std::uint8_t>(values, swap, out);
      break;
    case ScalarType::kI8:
      appendVoxels<std::int8_t>(values, swap, out);
      break;
    case ScalarType::kU16:
      appendVoxels<std::uint16_t>(values, swap, out);
      break;
    case ScalarType::kI16:
      appendVoxels<std::int16_t>(values, swap, out);
      break;
    case ScalarType::kU32:
      appendVoxels<std::uint32_t>(values, swap, out);
      break;
    case ScalarType::kI32:
      appendVoxels<std::int32_t>(values, swap, out);
      break;
    case ScalarType::kF32:
      appendVoxels<float>(values, swap, out);
      break;
    case ScalarType::kF64:
      appendVoxels<double>(values, swap, out);
      break;
  }
  return out;
}

std::string zlibBytes(const std::string& bytes) {
  return deflateBytes(bytes, MAX_WBITS);
}
std::string gzipBytes(const std::string& bytes) {
  return deflateBytes(bytes, MAX_WBITS + 16);
}

std::string randomBytes(std::size_t count, unsigned seed) {
  std::mt19937 generator(seed);
  std::string bytes(count, '\0');
  for (char& byte : bytes) byte = static_cast<char>(generator() & 0xff);
  return bytes;
}

std::vector<float> readAllVoxels(VolumeSource& volume) {
  const Index3 dims = volume.info().dims;
  std::vector<float> voxels(static_cast<std::size_t>(dims.volume()));
  volume.read({0, 0, 0}, dims, voxels.data());
  return voxels;
}

std::vector<std::vector<float>> readAllVoxelsConcurrently(VolumeSource& volume, int threadCount,
                                                          int repeats) {
  const Index3 dims = volume.info().dims;
  std::vector<std::vector<float>> results(
      static_cast<std::size_t>(threadCount),
      std::vector<float>(static_cast<std::size_t>(dims.volume())));
  std::vector<std::thread> threads;
  for (auto& result : results)
    threads.emplace_back([&] {
      for (int repeat = 0; repeat < repeats; ++repeat) volume.read({0, 0, 0}, dims, result.data());
    });
  for (auto& thread : threads) thread.join();
  return results;
}

::testing::AssertionResult voxelsEqual(VolumeSource& volume, const std::vector<double>& expected) {
  const std::vector<float> voxels = readAllVoxels(volume);
  if (voxels.size() != expected.size())
    return ::testing::AssertionFailure()
           << voxels.size() << " voxels, expected " << expected.size();
  for (std::size_t i = 0; i < voxels.size(); ++i)
    if (static_cast<double>(voxels[i]) != expected[i])
      return ::testing::AssertionFailure()
             << "voxel " << i << " is " << voxels[i] << ", expected " << expected[i];
  return ::testing::AssertionSuccess();
}

void PrintTo(const MalformedFileCase& c, std::ostream* out) {
  *out << c.name;
}

::testing::AssertionResult throwsInputError(const std::function<void()>& read,
                                            const std::vector<std::string>& parts) {
  try {
    read();
  } catch (const InputError& error) {
    const std::string message = error.what();
    for (const std::string& part : parts)
      if (message.find(part) == std::string::npos)
        return ::testing::AssertionFailure()
               << "the message \"" << message << "\" does not mention \"" << part << "\"";
    return ::testing::AssertionSuccess() << message;
  } catch (const std::exception& error) {
    return ::testing::AssertionFailure()
           << "threw something other than InputError: " << error.what();
  }
  return ::testing::AssertionFailure() << "did not throw";
}

std::pair<Index3, Index3> randomBox(Index3 dims, std::mt19937& random) {
  Index3 begin, count;
  for (int axis = 0; axis < 3; ++axis) {
    begin[axis] = std::uniform_int_distribution<std::int64_t>(0, dims[axis] - 1)(random);
    count[axis] = std::uniform_int_distribution<std::int64_t>(1, dims[axis] - begin[axis])(random);
  }
  return {begin, count};
}

namespace {

class Writer {
 public:
  Writer(std::size_t size, Endian endian) : bytes_(size, '\0'), endian_(endian) {}
  template <typename T>
  void put(std::size_t offset, T value) {
    char raw[sizeof(T)];
    std::memcpy(raw, &value, sizeof raw);
    if ((endian_ == Endian::kBig) == (std::endian::native == std::endian::little))
      for (std::size_t i = 0; i < sizeof raw / 2; ++i) std::swap(raw[i], raw[sizeof raw - 1 - i]);
    std::memcpy(bytes_.data() + offset, raw, sizeof raw);
  }
  void text(std::size_t offset, const std::string& text) {
    std::memcpy(bytes_.data() + offset, text.data(), text.size());
  }
  std::string bytes() const { return bytes_; }

 private:
  std::string bytes_;
  Endian endian_;
};

}  // namespace

std::string niftiHeader(const NiftiFields& f) {
  const bool one = f.version == 1;
  const std::size_t size = one ? 348 : 540;
  Writer w(size, f.endian);
  w.put<std::int32_t>(0, static_cast<std::int32_t>(size));
  if (one) {
    for (int i = 0; i < 8; ++i)
      w.put<std::int16_t>(40 + 2 * static_cast<std::size_t>(i),
                          static_cast<std::int16_t>(f.dim[static_cast<std::size_t>(i)]));
    w.put<std::int16_t>(70, static_cast<std::int16_t>(f.datatype));
    w.put<std::int16_t>(72, static_cast<std::int16_t>(f.bitpix));
    for (int i = 0; i < 8; ++i)
      w.put<float>(76 + 4 * static_cast<std::size_t>(i),
                   static_cast<float>(f.pixdim[static_cast<std::size_t>(i)]));
    w.put<float>(108, static_cast<float>(f.voxOffset < 0 ? (f.pair ? 0 : 352) : f.voxOffset));
    w.put<float>(112, static_cast<float>(f.slope));
    w.put<float>(116, static_cast<float>(f.intercept));
    w.put<std::int16_t>(252, static_cast<std::int16_t>(f.qformCode));
    w.put<std::int16_t>(254, static_cast<std::int16_t>(f.sformCode));
    for (int i = 0; i < 6; ++i)
      w.put<float>(256 + 4 * static_cast<std::size_t>(i),
                   static_cast<float>(f.quatern[static_cast<std::size_t>(i)]));
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 4; ++c)
        w.put<float>(
            280 + 16 * static_cast<std::size_t>(r) + 4 * static_cast<std::size_t>(c),
            static_cast<float>(f.srow[static_cast<std::size_t>(r)][static_cast<std::size_t>(c)]));
    w.text(344, std::string(f.pair ? "ni1" : "n+1") + '\0');
  } else {
    w.text(4, std::string(f.pair ? "ni2" : "n+2") + '\0' + "\r\n\032\n");
    w.put<std::int16_t>(12, static_cast<std::int16_t>(f.datatype));
    w.put<std::int16_t>(14, static_cast<std::int16_t>(f.bitpix));
    for (int i = 0; i < 8; ++i)
      w.put<std::int64_t>(16 + 8 * static_cast<std::size_t>(i), f.dim[static_cast<std::size_t>(i)]);
    for (int i = 0; i < 8; ++i)
      w.put<double>(104 + 8 * static_cast<std::size_t>(i), f.pixdim[static_cast<std::size_t>(i)]);
    w.put<std::int64_t>(
        168, static_cast<std::int64_t>(f.voxOffset < 0 ? (f.pair ? 0 : 544) : f.voxOffset));
    w.put<double>(176, f.slope);
    w.put<double>(184, f.intercept);
    w.put<std::int32_t>(344, f.qformCode);
    w.put<std::int32_t>(348, f.sformCode);
    for (int i = 0; i < 6; ++i)
      w.put<double>(352 + 8 * static_cast<std::size_t>(i), f.quatern[static_cast<std::size_t>(i)]);
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 4; ++c)
        w.put<double>(400 + 32 * static_cast<std::size_t>(r) + 8 * static_cast<std::size_t>(c),
                      f.srow[static_cast<std::size_t>(r)][static_cast<std::size_t>(c)]);
  }
  std::string header = w.bytes();
  if (f.pair) return header;
  header += std::string(4, '\0');  // no extensions
  if (f.voxOffset > static_cast<double>(header.size()))
    header.append(static_cast<std::size_t>(f.voxOffset) - header.size(), '\0');
  return header;
}

}  // namespace kinvis::testing
