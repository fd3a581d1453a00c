// The seed corpus (tests/fuzz/corpus/TARGET/seed-*): one small valid file per variant each
// reader supports, made here from the project's own test helpers, so that a campaign starts
// from inputs that reach past the header checks. Every checked-in seed must still be
// accepted by its target (a reader that starts refusing it would leave the campaign fuzzing
// error paths only). To rewrite the checked-in seeds after a format change:
//   KINVIS_WRITE_FUZZ_CORPUS=1 build/tests/kinvis_fuzz_tests --gtest_filter='FuzzSeeds.*'
#include <gtest/gtest.h>
#include <hdf5.h>
#include <openvdb/openvdb.h>

#include <cstdlib>
#include <filesystem>
#include <map>
#include <string>

#include "formats/hdf5_lock.h"
#include "tests/fuzz/fuzz_targets.h"
#include "tests/support/ball_store.h"
#include "tests/support/test_support.h"
#include "tests/support/volume_bytes.h"

namespace kinvis {
namespace {

namespace fs = std::filesystem;
using testing::encodeVoxels;
using testing::gzipBytes;
using testing::readFile;
using testing::sampleValues;
using testing::ScratchDir;
using testing::zlibBytes;

const fs::path kCorpus = fs::path(KINVIS_SOURCE_DIR) / "tests/fuzz/corpus";

std::string voxels(ScalarType type, std::int64_t count, Endian endian = Endian::kLittle) {
  return encodeVoxels(sampleValues(type, count), type, endian);
}

// A baseline TIFF of `pages` uncompressed little-endian u16 pages of 8 × 6 (each page's IFD
// after its pixels), written by hand: the seeds' only TIFF writer.
std::string tiffStack(int pages) {
  std::string file("II*\0\0\0\0\0", 8);
  const auto put32 = [&](std::size_t at, std::uint32_t value) {
    for (int b = 0; b < 4; ++b)
      file[at + static_cast<std::size_t>(b)] = static_cast<char>(value >> (8 * b));
  };
  const auto append16 = [&](std::uint16_t value) {
    file += static_cast<char>(value & 0xff);
    file += static_cast<char>(value >> 8);
  };
  const auto append32 = [&](std::uint32_t value) {
    append16(static_cast<std::uint16_t>(value & 0xffff));
    append16(static_cast<std::uint16_t>(value >> 16));
  };
  std::size_t link = 4;  // where the offset of the next IFD goes
  for (int page = 0; page < pages; ++page) {
    const auto pixels = static_cast<std::uint32_t>(file.size());
    file += encodeVoxels(sampleValues(ScalarType::kU16, 48), ScalarType::kU16, Endian::kLittle);
    put32(link, static_cast<std::uint32_t>(file.size()));
    // ImageWidth, ImageLength, BitsPerSample, Compression (none), Photometric (min is black),
    // StripOffsets, SamplesPerPixel, RowsPerStrip, StripByteCounts.
    const std::uint32_t entries[][3] = {{256, 4, 8}, {257, 4, 6}, {258, 3, 16},
                                        {259, 3, 1}, {262, 3, 1}, {273, 4, pixels},
                                        {277, 3, 1}, {278, 4, 6}, {279, 4, 96}};
    append16(static_cast<std::uint16_t>(std::size(entries)));
    for (const auto& [tag, type, value] : entries) {
      append16(static_cast<std::uint16_t>(tag));
      append16(static_cast<std::uint16_t>(type));
      append32(1);
      if (type == 3) {
        append16(static_cast<std::uint16_t>(value));
        append16(0);
      } else {
        append32(value);
      }
    }
    link = file.size();
    append32(0);
  }
  return file;
}

std::string nrrdHeader(const std::string& type, const std::string& encoding,
                       const std::string& more = {}) {
  return "NRRD0004\ntype: " + type + "\ndimension: 3\nsizes: 8 6 4\nencoding: " + encoding +
         "\nendian: little\nspacings: 0.5 1 2\n" + more + "\n";
}

std::string metaImageHeader(const std::string& type, bool compressed, std::size_t bytes) {
  return "ObjectType = Image\nNDims = 3\nDimSize = 8 6 4\nElementType = " + type +
         "\nElementSpacing = 0.5 1 2\nOffset = 1 -2 3\nBinaryData = True\n"
         "BinaryDataByteOrderMSB = False\nCompressedData = " +
         (compressed ? "True" : "False") + "\nCompressedDataSize = " + std::to_string(bytes) +
         "\nAnatomicalOrientation = RAI\nElementDataFile = LOCAL\n";
}

std::string inrFile(const std::string& typeLines, const std::string& body) {
  std::string header = "#INRIMAGE-4#{\nXDIM=8\nYDIM=6\nZDIM=4\nVDIM=1\n" + typeLines +
                       "CPU=decm\nVX=0.5\nVY=1\nVZ=2\n";
  const std::size_t used = header.size() + 4;
  header.append((used + 255) / 256 * 256 - used, '\n');
  return header + "##}\n" + body;
}

// An HDF5 file with an 8x6x4 /volume of `type`, chunked and compressed when asked.
std::string hdf5File(const ScratchDir& dir, hid_t type, bool chunked) {
  const std::string path = dir.file(chunked ? "chunked.h5" : "plain.h5");
  Hdf5Lock lock(hdf5Mutex());
  const hid_t file = H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
  const hsize_t dims[3] = {4, 6, 8};  // z, y, x
  const hid_t space = H5Screate_simple(3, dims, nullptr);
  const hid_t creation = H5Pcreate(H5P_DATASET_CREATE);
  if (chunked) {
    const hsize_t chunk[3] = {2, 3, 4};
    H5Pset_chunk(creation, 3, chunk);
    H5Pset_deflate(creation, 4);
  }
  const hid_t set = H5Dcreate2(file, "volume", type, space, H5P_DEFAULT, creation, H5P_DEFAULT);
  std::vector<float> values(8 * 6 * 4);
  for (std::size_t i = 0; i < values.size(); ++i) values[i] = static_cast<float>(i % 37);
  H5Dwrite(set, H5T_NATIVE_FLOAT, H5S_ALL, H5S_ALL, H5P_DEFAULT, values.data());
  H5Dclose(set);
  H5Pclose(creation);
  H5Sclose(space);
  H5Fclose(file);
  return readFile(path);
}

std::string vdbFile(const ScratchDir& dir) {
  openvdb::initialize();
  auto grid = openvdb::FloatGrid::create(0.0f);
  grid->setName("density");
  grid->setTransform(openvdb::math::Transform::createLinearTransform(0.5));
  auto accessor = grid->getAccessor();
  for (openvdb::Coord c : openvdb::CoordBBox({-2, -2, -2}, {5, 3, 1}))
    accessor.setValue(c, static_cast<float>(c.x() * c.x() + c.y() * c.y() + c.z() * c.z()));
  const std::string path = dir.file("box.vdb");
  openvdb::io::File(path).write({grid});
  return readFile(path);
}

const char* const kTetrahedronPlyHeader =
    "ply\nformat %s 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
    "property float z\nelement face 4\nproperty list uchar int vertex_indices\nend_header\n";

std::string plyHeader(const char* format) {
  char text[512];
  std::snprintf(text, sizeof text, kTetrahedronPlyHeader, format);
  return text;
}

std::string binaryPly() {
  std::string bytes = plyHeader("binary_little_endian");
  const float positions[4][3] = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
  bytes.append(reinterpret_cast<const char*>(positions), sizeof positions);
  const int faces[4][3] = {{0, 2, 1}, {0, 1, 3}, {0, 3, 2}, {1, 2, 3}};
  for (const auto& face : faces) {
    bytes += '\3';
    bytes.append(reinterpret_cast<const char*>(face), sizeof face);
  }
  return bytes;
}

std::string binaryStl() {
  std::string bytes(80, ' ');
  const std::uint32_t count = 4;
  bytes.append(reinterpret_cast<const char*>(&count), 4);
  const float p[4][3] = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
  const int faces[4][3] = {{0, 2, 1}, {0, 1, 3}, {0, 3, 2}, {1, 2, 3}};
  for (const auto& face : faces) {
    const float normal[3] = {0, 0, 0};
    bytes.append(reinterpret_cast<const char*>(normal), sizeof normal);
    for (const int corner : face) bytes.append(reinterpret_cast<const char*>(p[corner]), 12);
    bytes.append(2, '\0');
  }
  return bytes;
}

// A 16^3 sphere in 8^3 bricks: two levels, a few kilobytes, so that mutations stay fast. The
// checked-in seed-sphere is format version 1 (kept: its reading is still fuzzed); these are
// version 2, with a u16 scalar and a float one (uint16 over each brick's range).
std::string smallStore(const ScratchDir& dir, ScalarType type) {
  const std::string path = dir.file("sphere-" + std::string(scalarTypeName(type)) + ".kvs");
  testing::writeBallStore(path, {16, 16, 16}, 8, 0.35, false, type);
  return readFile(path);
}

// Every seed, by target and file name.
std::map<std::string, std::map<std::string, std::string>> makeSeeds(const ScratchDir& dir) {
  std::map<std::string, std::map<std::string, std::string>> seeds;
  const std::int64_t n = 8 * 6 * 4;
  seeds["raw"]["seed-u16"] = std::string("\7\5\3\2", 4) + voxels(ScalarType::kU16, n);
  seeds["raw"]["seed-f32-big-endian"] =
      std::string("\7\5\3\x86", 4) + voxels(ScalarType::kF32, n, Endian::kBig);

  seeds["nrrd"]["seed-raw-u16"] = nrrdHeader("unsigned short", "raw") + voxels(ScalarType::kU16, n);
  seeds["nrrd"]["seed-gzip-f32"] =
      nrrdHeader("float", "gzip") + gzipBytes(voxels(ScalarType::kF32, n));
  seeds["nrrd"]["seed-space-directions-u8"] =
      "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 8 6 4\nencoding: raw\n"
      "space: left-posterior-superior\nspace directions: (0.5,0,0) (0,1,0) (0,0,2)\n"
      "space origin: (1,2,3)\n\n" +
      voxels(ScalarType::kU8, n);

  const std::string u16 = voxels(ScalarType::kU16, n);
  seeds["metaimage"]["seed-raw-u16"] = metaImageHeader("MET_USHORT", false, u16.size()) + u16;
  const std::string deflated = zlibBytes(voxels(ScalarType::kF32, n));
  seeds["metaimage"]["seed-zlib-f32"] =
      metaImageHeader("MET_FLOAT", true, deflated.size()) + deflated;

  const std::string inrU16 =
      inrFile("TYPE=unsigned fixed\nPIXSIZE=16 bits\n", voxels(ScalarType::kU16, n));
  seeds["inr"]["seed-u16"] = inrU16;
  seeds["inr"]["seed-f32"] = inrFile("TYPE=float\nPIXSIZE=32 bits\n", voxels(ScalarType::kF32, n));
  seeds["inr_gz"]["seed-u16"] = gzipBytes(inrU16);

  // NIfTI: a flipped, permuted sform over u16 (the oriented reads), a NIfTI-2 series of two
  // f32 volumes with a slope (the value map), both byte orders.
  testing::NiftiFields sform;
  sform.dim = {3, 8, 6, 4, 1, 1, 1, 1};
  sform.datatype = 512;
  sform.bitpix = 16;
  sform.sformCode = 1;
  sform.srow = {{{0, -1, 0, 5}, {0.5, 0, 0, 0}, {0, 0, 2, -3}}};
  const std::string niftiU16 = testing::niftiHeader(sform) + voxels(ScalarType::kU16, n);
  seeds["nifti"]["seed-sform-u16"] = niftiU16;
  testing::NiftiFields series;
  series.version = 2;
  series.endian = Endian::kBig;
  series.dim = {4, 8, 6, 4, 2, 1, 1, 1};
  series.datatype = 16;
  series.bitpix = 32;
  series.slope = 2;
  series.intercept = -1;
  series.qformCode = 1;
  series.quatern = {0, 0, 0.70710678, 1, 2, 3};
  series.pixdim = {-1, 0.5, 1, 2, 0, 0, 0, 0};
  seeds["nifti"]["seed-v2-series-f32"] =
      testing::niftiHeader(series) + voxels(ScalarType::kF32, 2 * n, Endian::kBig);
  seeds["nifti_gz"]["seed-sform-u16"] = gzipBytes(niftiU16);

  seeds["tiff"]["seed-u16-pages"] = tiffStack(4);

  seeds["hdf5_volume"]["seed-contiguous-u16"] = hdf5File(dir, H5T_STD_U16LE, false);
  seeds["hdf5_volume"]["seed-chunked-deflate-f32"] = hdf5File(dir, H5T_IEEE_F32LE, true);

  seeds["vdb"]["seed-float-grid"] = vdbFile(dir);

  seeds["mesh_obj"]["seed-tetrahedron"] =
      "# a tetrahedron\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n";
  seeds["mesh_obj"]["seed-quad-normals"] =
      "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvn 0 0 1\nf 1//1 2//1 3//1 4//1\n";
  seeds["mesh_off"]["seed-tetrahedron"] =
      "OFF\n# a tetrahedron\n4 4 6\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 2 1\n3 0 1 3\n3 0 3 2\n"
      "3 1 2 3\n";
  seeds["mesh_off"]["seed-colored-quad"] =
      "COFF\n4 1 0\n0 0 0 255 0 0 255\n1 0 0 0 255 0 255\n1 1 0 0 0 255 255\n"
      "0 1 0 9 9 9 255\n4 0 1 2 3\n";
  seeds["mesh_ply"]["seed-ascii"] =
      plyHeader("ascii") + "0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n";
  seeds["mesh_ply"]["seed-binary"] = binaryPly();
  seeds["mesh_stl"]["seed-ascii"] =
      "solid t\nfacet normal 0 0 -1\nouter loop\nvertex 0 0 0\nvertex 0 1 0\nvertex 1 0 0\n"
      "endloop\nendfacet\nfacet normal 0 -1 0\nouter loop\nvertex 0 0 0\nvertex 1 0 0\n"
      "vertex 0 0 1\nendloop\nendfacet\nendsolid t\n";
  seeds["mesh_stl"]["seed-binary"] = binaryStl();

  seeds["store"]["seed-sphere-v2"] = smallStore(dir, ScalarType::kU16);
  seeds["store"]["seed-sphere-v2-f32"] = smallStore(dir, ScalarType::kF32);
  return seeds;
}

TEST(FuzzSeeds, EverySeedIsAcceptedByItsTarget) {
  ScratchDir dir("fuzz-seeds");
  const auto seeds = makeSeeds(dir);
  for (const auto& target : fuzz::targets())
    EXPECT_TRUE(seeds.count(std::string(target.name))) << target.name << " has no seed";
  fuzz::initialize();
  const char* write = std::getenv("KINVIS_WRITE_FUZZ_CORPUS");
  for (const auto& [name, files] : seeds) {
    const fuzz::Target* target = fuzz::findTarget(name);
    ASSERT_NE(target, nullptr) << name;
    for (const auto& [file, bytes] : files) {
      const auto* data = reinterpret_cast<const std::uint8_t*>(bytes.data());
      EXPECT_EQ(target->run(data, bytes.size()), fuzz::Outcome::kAccepted) << name << "/" << file;
      if (write != nullptr && std::string(write) == "1") {
        fs::create_directories(kCorpus / name);
        testing::writeFile((kCorpus / name / file).string(), bytes);
      }
    }
  }
}

// The checked-in seeds still reach past the readers' checks.
TEST(FuzzSeeds, TheCheckedInSeedsAreStillAccepted) {
  fuzz::initialize();
  int seen = 0;
  for (const auto& target : fuzz::targets()) {
    const fs::path folder = kCorpus / target.name;
    ASSERT_TRUE(fs::is_directory(folder)) << folder;
    for (const auto& entry : fs::directory_iterator(folder)) {
      if (entry.path().filename().string().rfind("seed-", 0) != 0) continue;
      const std::string bytes = readFile(entry.path().string());
      const auto* data = reinterpret_cast<const std::uint8_t*>(bytes.data());
      EXPECT_EQ(target.run(data, bytes.size()), fuzz::Outcome::kAccepted) << entry.path();
      ++seen;
    }
  }
  EXPECT_GE(seen, static_cast<int>(fuzz::targets().size()));
}

}  // namespace
}  // namespace kinvis
