#include "tests/fuzz/fuzz_targets.h"

#include <hdf5.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <filesystem>
#include <fstream>
#include <functional>
#include <new>

#include "base/error.h"
#include "base/progress.h"
#include "formats/hdf5_lock.h"
#include "formats/mesh_reader.h"
#include "formats/open_volume.h"
#include "formats/store.h"
#include "formats/store_inspect.h"

namespace kinvis::fuzz {
namespace {

namespace fs = std::filesystem;

// Readers take paths, so each input becomes a file in a folder of this process's own (in
// /dev/shm where there is one: a campaign writes millions), removed at exit.
class Scratch {
 public:
  Scratch() {
    const fs::path base =
        fs::is_directory("/dev/shm") ? fs::path("/dev/shm") : fs::temp_directory_path();
    folder_ = base / ("kinvis-fuzz-" + std::to_string(::getpid()));
    fs::create_directories(folder_);
  }
  ~Scratch() {
    std::error_code ignored;
    fs::remove_all(folder_, ignored);
  }
  Scratch(const Scratch&) = delete;
  Scratch& operator=(const Scratch&) = delete;

  std::string write(const std::uint8_t* data, std::size_t size, const std::string& name) const {
    // Whatever a previous input left (a spooled gzip body) goes first.
    std::error_code ignored;
    for (const auto& entry : fs::directory_iterator(folder_, ignored))
      fs::remove_all(entry, ignored);
    const fs::path path = folder_ / name;
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    out.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
    out.close();
    if (!out) {
      std::fprintf(stderr, "fuzz: cannot write %s\n", path.c_str());
      std::abort();
    }
    return path.string();
  }
  std::string folder() const { return folder_.string(); }

 private:
  fs::path folder_;
};

const Scratch& scratch() {
  static const Scratch instance;
  return instance;
}

// The only errors a bad input may raise: it is malformed (exit 3) or asks for more than the
// machine has (exit 5). Anything else is a finding and aborts, so libFuzzer keeps the input.
// Every HDF5 file, dataset, attribute and type a reader opened is closed again once it is
// gone, on the error paths too: an identifier left open keeps its memory (a long campaign on
// hdf5_volume ran out of it) and, for a file, keeps it open.
void expectNoOpenHdf5Objects() {
  Hdf5Lock lock(hdf5Mutex());
  const ssize_t open = H5Fget_obj_count(H5F_OBJ_ALL, H5F_OBJ_ALL);
  if (open > 0) {
    std::fprintf(stderr, "fuzz: %zd HDF5 objects are still open after the input\n", open);
    std::abort();
  }
}

Outcome inputErrorsOnly(const std::function<void()>& action) {
  try {
    action();
    expectNoOpenHdf5Objects();
    return Outcome::kAccepted;
  } catch (const Error& error) {
    expectNoOpenHdf5Objects();
    if (error.code() == ExitCode::kBadInput || error.code() == ExitCode::kResources)
      return Outcome::kRejected;
    std::fprintf(stderr, "fuzz: an error of exit code %d, not a bad-input error: %s\n",
                 static_cast<int>(error.code()), error.what());
  } catch (const std::bad_alloc&) {
    std::fprintf(stderr, "fuzz: std::bad_alloc (an allocation the input's size did not bound)\n");
  } catch (const std::exception& error) {
    std::fprintf(stderr, "fuzz: an exception that is not a kinvis error: %s\n", error.what());
  } catch (...) {
    std::fprintf(stderr, "fuzz: an exception of unknown type\n");
  }
  std::abort();
}

// A reader that says it opened must read what it describes: every voxel when there are at
// most 2^22 (16 MiB of floats; an input's declared size is checked against its bytes, but a
// compressed body may legitimately inflate far), else the first and last slices.
void readVolume(VolumeSource& volume) {
  const Index3 dims = volume.info().dims;
  const std::int64_t slice = dims.x * dims.y;
  constexpr std::int64_t kMaxVoxels = std::int64_t{1} << 22;
  std::vector<float> voxels;
  auto readSlab = [&](std::int64_t z, std::int64_t depth) {
    voxels.resize(static_cast<std::size_t>(slice * depth));
    volume.read({0, 0, z}, {dims.x, dims.y, depth}, voxels.data());
  };
  if (slice > kMaxVoxels) {
    voxels.resize(static_cast<std::size_t>(std::min<std::int64_t>(dims.x, kMaxVoxels)));
    volume.read({0, 0, 0}, {static_cast<std::int64_t>(voxels.size()), 1, 1}, voxels.data());
  } else if (slice * dims.z > kMaxVoxels) {
    readSlab(0, 1);
    readSlab(dims.z - 1, 1);
  } else {
    readSlab(0, dims.z);
  }
}

Outcome volumeFile(const std::uint8_t* data, std::size_t size, const std::string& name,
                   const std::string& suffix = {}) {
  const std::string path = scratch().write(data, size, name);
  return inputErrorsOnly([&] {
    VolumeRequest request;
    request.input = path + suffix;
    request.spoolDir = scratch().folder();
    const std::unique_ptr<VolumeSource> volume = openVolume(request);
    readVolume(*volume);
  });
}

// Raw input has no header: the first 4 bytes choose the dimensions (1 to 64 each), the type
// and the byte order the command line would give, and the rest is the file.
Outcome raw(const std::uint8_t* data, std::size_t size) {
  if (size < 4) return Outcome::kRejected;
  constexpr ScalarType kTypes[] = {ScalarType::kU8,  ScalarType::kI8,  ScalarType::kU16,
                                   ScalarType::kI16, ScalarType::kU32, ScalarType::kI32,
                                   ScalarType::kF32, ScalarType::kF64};
  const std::string path = scratch().write(data + 4, size - 4, "input.raw");
  return inputErrorsOnly([&] {
    VolumeRequest request;
    request.input = path;
    request.spoolDir = scratch().folder();
    request.raw.dims = Index3{1 + data[0] % 64, 1 + data[1] % 64, 1 + data[2] % 64};
    request.raw.type = kTypes[data[3] % std::size(kTypes)];
    request.raw.endian = (data[3] & 0x80) != 0 ? Endian::kBig : Endian::kLittle;
    readVolume(*openVolume(request));
  });
}

Outcome nrrd(const std::uint8_t* data, std::size_t size) {
  return volumeFile(data, size, "input.nrrd");
}
Outcome metaImage(const std::uint8_t* data, std::size_t size) {
  return volumeFile(data, size, "input.mha");
}
Outcome inr(const std::uint8_t* data, std::size_t size) {
  return volumeFile(data, size, "input.inr");
}
Outcome inrGzip(const std::uint8_t* data, std::size_t size) {
  return volumeFile(data, size, "input.inr.gz");
}
Outcome nifti(const std::uint8_t* data, std::size_t size) {
  return volumeFile(data, size, "input.nii");
}
Outcome niftiGzip(const std::uint8_t* data, std::size_t size) {
  return volumeFile(data, size, "input.nii.gz");
}
Outcome tiff(const std::uint8_t* data, std::size_t size) {
  return volumeFile(data, size, "input.tif");
}
Outcome hdf5Volume(const std::uint8_t* data, std::size_t size) {
  return volumeFile(data, size, "input.h5", ":/volume");
}
Outcome vdb(const std::uint8_t* data, std::size_t size) {
  return volumeFile(data, size, "input.vdb");
}

// A mesh that reads must be one: every corner a vertex of it, every coordinate finite.
Outcome mesh(const std::uint8_t* data, std::size_t size, const char* name) {
  const std::string path = scratch().write(data, size, name);
  return inputErrorsOnly([&] {
    const TriangleMesh read = readMesh(path);
    for (const auto& triangle : read.triangles)
      for (const std::uint32_t corner : triangle)
        if (corner >= read.positions.size()) {
          std::fprintf(stderr, "fuzz: readMesh gave a corner %u of %zu vertices\n", corner,
                       read.positions.size());
          std::abort();
        }
    for (const Vec3f& p : read.positions)
      if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z)) {
        std::fprintf(stderr, "fuzz: readMesh gave a non-finite vertex\n");
        std::abort();
      }
  });
}
Outcome meshObj(const std::uint8_t* data, std::size_t size) {
  return mesh(data, size, "input.obj");
}
Outcome meshOff(const std::uint8_t* data, std::size_t size) {
  return mesh(data, size, "input.off");
}
Outcome meshPly(const std::uint8_t* data, std::size_t size) {
  return mesh(data, size, "input.ply");
}
Outcome meshStl(const std::uint8_t* data, std::size_t size) {
  return mesh(data, size, "input.stl");
}

// What `info --verify` and a render do with a store: open it (as complete, else as an
// interrupted one, as --resume does), summarise it, verify every chunk, and read and sample the
// first bricks of every level.
Outcome storeFile(const std::uint8_t* data, std::size_t size) {
  using namespace store;
  const std::string path = scratch().write(data, size, "input.kvs");
  return inputErrorsOnly([&] {
    std::unique_ptr<StoreReader> reader;
    try {
      reader = StoreReader::open(path);
    } catch (const InputError&) {
      reader = StoreReader::openInterrupted(path);
    }
    summarizeStore(*reader, path);
    Progress quiet(ProgressStyle::kQuiet);
    verifyStore(*reader, quiet);
    const auto levels = static_cast<int>(reader->metadata().levels.size());
    for (int level = 0; level < levels; ++level) {
      scalarDistribution(*reader, level);
      const std::int64_t rows = std::min<std::int64_t>(reader->indexRows(level), 8);
      for (const BrickRecord& record : reader->readIndex(level, 0, rows)) {
        BrickFields fields;
        if (reader->readBrick(level, record, fields) != ChunkStatus::kOk) continue;
        // Touch every sample, so a short decode shows as a sanitizer report.
        float sum = 0;
        for (const float v : fields.scalar) sum += v;
        for (const float v : fields.opacity) sum += v;
        for (const Vec3f& g : fields.gradient) sum += g.x;
        if (fields.scalar.size() != fields.opacity.size()) {
          std::fprintf(stderr, "fuzz: a brick's fields differ in size\n");
          std::abort();
        }
        // The packed form the runtime's cache keeps, every sample decoded.
        PackedBrick packed;
        if (reader->readPackedBrick(level, record, packed) != ChunkStatus::kOk) {
          std::fprintf(stderr, "fuzz: a brick read as floats fails read packed\n");
          std::abort();
        }
        const std::size_t count = packed.size();
        if (count != fields.scalar.size()) {
          std::fprintf(stderr, "fuzz: a packed brick's samples differ in number from its floats\n");
          std::abort();
        }
        for (std::size_t i = 0; i < count; ++i)
          sum += packed.gradientAt(i).y + packed.k1At(i) + packed.directionAt(i).z;
        volatile float sink = sum;
        (void)sink;
      }
    }
  });
}

}  // namespace

const std::vector<Target>& targets() {
  static const std::vector<Target> all = {
      {"raw", "raw voxels, dimensions and type from the first 4 bytes", raw},
      {"nrrd", "NRRD with its data attached (raw, gzip, ascii ...)", nrrd},
      {"metaimage", "MetaImage .mha (data LOCAL, raw or zlib)", metaImage},
      {"inr", "INR (.inr)", inr},
      {"inr_gz", "INR in a gzip stream (.inr.gz)", inrGzip},
      {"nifti", "NIfTI-1 or -2 (.nii)", nifti},
      {"nifti_gz", "NIfTI in a gzip stream (.nii.gz)", niftiGzip},
      {"tiff", "a multi-page TIFF stack (.tif) through libtiff", tiff},
      {"hdf5_volume", "an HDF5 file's /volume dataset", hdf5Volume},
      {"vdb", "an OpenVDB file's first scalar grid", vdb},
      {"mesh_obj", "an OBJ mesh", meshObj},
      {"mesh_off", "an OFF mesh", meshOff},
      {"mesh_ply", "a PLY mesh (ascii or binary)", meshPly},
      {"mesh_stl", "an STL mesh (ascii or binary)", meshStl},
      {"store", "a kinvis store: open, summarise, verify, read and sample bricks", storeFile},
  };
  return all;
}

const Target* findTarget(std::string_view name) {
  for (const Target& target : targets())
    if (target.name == name) return &target;
  return nullptr;
}

void initialize() {
  // The libraries read in this process, not in a reader child (base/isolated_worker.h): a crash
  // inside one must reach libFuzzer, to be kept and sorted (tests/fuzz/README.md), and a fork
  // per input would slow the campaign down to a crawl. Before the first reader asks.
  ::setenv("KINVIS_ISOLATION", "off", 1);
  scratch();
}

}  // namespace kinvis::fuzz
