// The store's HDF5 container (formats/STORE.md). Every HDF5 call holds hdf5Mutex().
#include <blosc.h>
#include <hdf5.h>

#include <algorithm>
#include <cstring>
#include <filesystem>
#include <type_traits>

#include <nlohmann/json.hpp>

#include "base/check.h"
#include "base/error.h"
#include "formats/brick_codec.h"
#include "formats/hdf5_lock.h"
#include "formats/store.h"

namespace kinvis::store {
namespace {

constexpr H5Z_filter_t kBloscFilter = 32001;
// Rows per chunk of the index and empty tables. HDF5 allocates whole chunks, so a level with
// few bricks gets a chunk of its brick count rather than 4096 rows (256 KiB of index).
constexpr hsize_t kIndexChunkRows = 1024;  // 64 KiB of index rows per HDF5 chunk

// Owns one HDF5 identifier and closes it with the matching H5*close.
class Handle {
 public:
  using Closer = herr_t (*)(hid_t);
  Handle() = default;
  Handle(hid_t id, Closer closer) : id_(id), closer_(closer) {}
  Handle(Handle&& other) noexcept : id_(other.id_), closer_(other.closer_) { other.id_ = -1; }
  Handle& operator=(Handle&& other) noexcept {
    if (this != &other) {
      reset();
      id_ = other.id_;
      closer_ = other.closer_;
      other.id_ = -1;
    }
    return *this;
  }
  ~Handle() { reset(); }
  void reset() {
    if (id_ >= 0 && closer_) closer_(id_);
    id_ = -1;
  }
  hid_t get() const { return id_; }
  bool valid() const { return id_ >= 0; }

 private:
  hid_t id_ = -1;
  Closer closer_ = nullptr;
};

// The Blosc filter, registered in-process under its standard id so that datasets can be created
// (and read through H5Dread in tests) without the plugin; h5dump and h5py use the plugin.
size_t bloscFilter(unsigned flags, size_t cdNelmts, const unsigned cdValues[], size_t nbytes,
                   size_t* bufSize, void** buf) {
  if (flags & H5Z_FLAG_REVERSE) {
    std::size_t outBytes = 0, cbytes = 0, blocksize = 0;
    blosc_cbuffer_sizes(*buf, &outBytes, &cbytes, &blocksize);
    if (cbytes != nbytes || outBytes == 0) return 0;
    void* out = std::malloc(outBytes);
    if (!out) return 0;
    if (blosc_decompress_ctx(*buf, out, outBytes, 1) <= 0) {
      std::free(out);
      return 0;
    }
    std::free(*buf);
    *buf = out;
    *bufSize = outBytes;
    return outBytes;
  }
  const int typeSize = cdNelmts > 2 ? static_cast<int>(cdValues[2]) : 1;
  const int level = cdNelmts > 4 ? static_cast<int>(cdValues[4]) : 5;
  const int shuffle = cdNelmts > 5 ? static_cast<int>(cdValues[5]) : 1;
  const char* compressor = "lz4";
  if (cdNelmts > 6) blosc_compcode_to_compname(static_cast<int>(cdValues[6]), &compressor);
  const std::size_t outBytes = nbytes + BLOSC_MAX_OVERHEAD;
  void* out = std::malloc(outBytes);
  if (!out) return 0;
  const int written = blosc_compress_ctx(level, shuffle, static_cast<std::size_t>(typeSize), nbytes,
                                         *buf, out, outBytes, compressor, 0, 1);
  if (written <= 0) {
    std::free(out);
    return 0;
  }
  std::free(*buf);
  *buf = out;
  *bufSize = outBytes;
  return static_cast<size_t>(written);
}

void initializeHdf5() {
  static bool done = [] {
    H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
    if (H5Zfilter_avail(kBloscFilter) <= 0) {
      static const H5Z_class2_t kClass = {H5Z_CLASS_T_VERS, kBloscFilter, 1,       1,
                                          "blosc",          nullptr,      nullptr, bloscFilter};
      H5Zregister(&kClass);
    }
    return true;
  }();
  (void)done;
}

hid_t halfFloatType() {
  // The layout h5py maps to numpy.float16.
  static hid_t type = [] {
    const hid_t t = H5Tcopy(H5T_IEEE_F32LE);
    H5Tset_fields(t, 15, 10, 5, 0, 10);
    H5Tset_size(t, 2);
    H5Tset_ebias(t, 15);
    H5Tlock(t);
    return t;
  }();
  return type;
}

hid_t fileTypeOfScalar(ScalarType type) {
  switch (type) {
    case ScalarType::kU8:
      return H5T_STD_U8LE;
    case ScalarType::kI8:
      return H5T_STD_I8LE;
    case ScalarType::kU16:
      return H5T_STD_U16LE;
    case ScalarType::kI16:
      return H5T_STD_I16LE;
    case ScalarType::kF32:
      return H5T_IEEE_F32LE;
    default:
      break;
  }
  KINVIS_CHECK(false && "unsupported stored scalar type");
  return -1;
}

hid_t fileTypeOfField(Field field, ScalarType scalar) {
  switch (field) {
    case Field::kScalar:
      return fileTypeOfScalar(scalar);
    case Field::kGradient:
      return H5T_STD_I16LE;
    case Field::kCurvature:
      return halfFloatType();
    case Field::kDirection:
      return H5T_STD_I8LE;
    case Field::kOpacity:
      return H5T_STD_U8LE;
  }
  return -1;
}

// The index tables' rows are BrickRecord and EmptyRun themselves, described to HDF5 member by
// member (matched by name to the file's compound types).
static_assert(std::is_standard_layout_v<BrickRecord> && std::is_standard_layout_v<EmptyRun>);

Handle indexRowType() {
  Handle type(H5Tcreate(H5T_COMPOUND, sizeof(BrickRecord)), H5Tclose);
  const hsize_t five = kFieldCount;
  Handle u32x5(H5Tarray_create2(H5T_NATIVE_UINT32, 1, &five), H5Tclose);
  H5Tinsert(type.get(), "key", HOFFSET(BrickRecord, key), H5T_NATIVE_UINT64);
  H5Tinsert(type.get(), "scalar_min", HOFFSET(BrickRecord, scalarMin), H5T_NATIVE_FLOAT);
  H5Tinsert(type.get(), "scalar_max", HOFFSET(BrickRecord, scalarMax), H5T_NATIVE_FLOAT);
  H5Tinsert(type.get(), "opacity_max", HOFFSET(BrickRecord, opacityMax), H5T_NATIVE_FLOAT);
  H5Tinsert(type.get(), "gradient_scale", HOFFSET(BrickRecord, gradientScale), H5T_NATIVE_FLOAT);
  H5Tinsert(type.get(), "bytes", HOFFSET(BrickRecord, bytes), u32x5.get());
  H5Tinsert(type.get(), "crc32", HOFFSET(BrickRecord, crc32), u32x5.get());
  return type;
}

Handle emptyRowType() {
  Handle type(H5Tcreate(H5T_COMPOUND, sizeof(EmptyRun)), H5Tclose);
  H5Tinsert(type.get(), "first_key", HOFFSET(EmptyRun, firstKey), H5T_NATIVE_UINT64);
  H5Tinsert(type.get(), "count", HOFFSET(EmptyRun, count), H5T_NATIVE_UINT64);
  H5Tinsert(type.get(), "scalar_min", HOFFSET(EmptyRun, scalarMin), H5T_NATIVE_FLOAT);
  H5Tinsert(type.get(), "scalar_max", HOFFSET(EmptyRun, scalarMax), H5T_NATIVE_FLOAT);
  return type;
}

// --- attributes -----------------------------------------------------------------------------

void writeStringAttribute(hid_t object, const char* name, const std::string& value) {
  Handle type(H5Tcopy(H5T_C_S1), H5Tclose);
  H5Tset_size(type.get(), std::max<std::size_t>(value.size(), 1));
  H5Tset_strpad(type.get(), H5T_STR_NULLPAD);
  H5Tset_cset(type.get(), H5T_CSET_UTF8);
  Handle space(H5Screate(H5S_SCALAR), H5Sclose);
  Handle attribute(H5Acreate2(object, name, type.get(), space.get(), H5P_DEFAULT, H5P_DEFAULT),
                   H5Aclose);
  const std::string padded = value.empty() ? std::string(1, '\0') : value;
  H5Awrite(attribute.get(), type.get(), padded.data());
}

template <typename T>
void writeArrayAttribute(hid_t object, const char* name, hid_t fileType, hid_t memType,
                         const T* values, hsize_t count) {
  Handle space(count == 0 ? H5Screate(H5S_SCALAR) : H5Screate_simple(1, &count, nullptr), H5Sclose);
  Handle attribute(H5Acreate2(object, name, fileType, space.get(), H5P_DEFAULT, H5P_DEFAULT),
                   H5Aclose);
  H5Awrite(attribute.get(), memType, values);
}

void writeIntAttribute(hid_t object, const char* name, std::int64_t value) {
  writeArrayAttribute(object, name, H5T_STD_I64LE, H5T_NATIVE_INT64, &value, 0);
}

void writeIndex3Attribute(hid_t object, const char* name, Index3 value) {
  const std::int64_t values[3] = {value.x, value.y, value.z};
  writeArrayAttribute(object, name, H5T_STD_I64LE, H5T_NATIVE_INT64, values, 3);
}

void writeVec3Attribute(hid_t object, const char* name, Vec3d value) {
  const double values[3] = {value.x, value.y, value.z};
  writeArrayAttribute(object, name, H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, values, 3);
}

struct AttributeReader {
  hid_t object;
  std::string where;

  Handle openAttribute(const char* name) const {
    if (H5Aexists(object, name) <= 0)
      throw InputError(std::string("missing attribute '") + name + "'", where,
                       "is this a kinvis store?");
    return Handle(H5Aopen(object, name, H5P_DEFAULT), H5Aclose);
  }
  std::string string(const char* name) const {
    Handle attribute = openAttribute(name);
    Handle type(H5Aget_type(attribute.get()), H5Tclose);
    if (H5Tget_class(type.get()) != H5T_STRING || H5Tis_variable_str(type.get()) > 0)
      throw InputError(std::string("attribute '") + name + "' is not a fixed-length string", where);
    std::string value(H5Tget_size(type.get()), '\0');
    Handle memType(H5Tcopy(H5T_C_S1), H5Tclose);
    H5Tset_size(memType.get(), value.size());
    H5Tset_strpad(memType.get(), H5T_STR_NULLPAD);
    H5Tset_cset(memType.get(), H5Tget_cset(type.get()));
    if (H5Aread(attribute.get(), memType.get(), value.data()) < 0)
      throw InputError(std::string("cannot read attribute '") + name + "'", where);
    value.resize(std::strlen(value.c_str()));
    return value;
  }
  template <typename T>
  std::vector<T> array(const char* name, hid_t memType, std::size_t expected) const {
    Handle attribute = openAttribute(name);
    Handle space(H5Aget_space(attribute.get()), H5Sclose);
    const auto count = static_cast<std::size_t>(H5Sget_simple_extent_npoints(space.get()));
    if (count != expected)
      throw InputError(std::string("attribute '") + name + "' has " + std::to_string(count) +
                           " values, expected " + std::to_string(expected),
                       where);
    std::vector<T> values(count);
    if (H5Aread(attribute.get(), memType, values.data()) < 0)
      throw InputError(std::string("cannot read attribute '") + name + "'", where);
    return values;
  }
  std::int64_t integer(const char* name) const {
    return array<std::int64_t>(name, H5T_NATIVE_INT64, 1)[0];
  }
  Index3 index3(const char* name) const {
    const auto v = array<std::int64_t>(name, H5T_NATIVE_INT64, 3);
    return {v[0], v[1], v[2]};
  }
  Vec3d vec3(const char* name) const {
    const auto v = array<double>(name, H5T_NATIVE_DOUBLE, 3);
    return {v[0], v[1], v[2]};
  }
};

// The same files, levels and key ranges (the checksums are known only once a run has finished).
bool samePartitionLayout(const std::vector<Partition>& a, const std::vector<Partition>& b) {
  return std::equal(a.begin(), a.end(), b.begin(), b.end(),
                    [](const Partition& x, const Partition& y) {
                      return x.file == y.file && x.level == y.level && x.firstKey == y.firstKey &&
                             x.endKey == y.endKey;
                    });
}

bool isPartitioned(const StoreMetadata& meta, int level) {
  return std::any_of(meta.partitions.begin(), meta.partitions.end(),
                     [level](const Partition& partition) { return partition.level == level; });
}

std::string levelGroupName(int level) {
  return "/levels/" + std::to_string(level);
}

// HDF5 chunk offsets are in dataset elements, slowest axis first.
std::vector<hsize_t> chunkOffset(Index3 brick, int brickSize, Field field) {
  std::vector<hsize_t> offset = {static_cast<hsize_t>(brick.z * brickSize),
                                 static_cast<hsize_t>(brick.y * brickSize),
                                 static_cast<hsize_t>(brick.x * brickSize)};
  // Every field but the scalar and the opacity has a component axis, in every version.
  if (field != Field::kScalar && field != Field::kOpacity) offset.push_back(0);
  return offset;
}

std::string metadataJsonOfCompression(const Compression& compression) {
  return nlohmann::json{{"codec", "blosc"},
                        {"compressor", compression.compressor},
                        {"clevel", compression.level},
                        {"shuffle", compression.shuffle}}
      .dump();
}

// --- writer ---------------------------------------------------------------------------------

// HDF5's metadata cache may grow to 32 MiB by default; 4 MiB holds a store's chunk indexes
// comfortably and keeps --memory-limit meaningful for small limits.
// Reads of one metadata block before a SWMR reader calls it damaged (see the reader).
constexpr unsigned kMetadataReadAttempts = 8;

void limitMetadataCache(hid_t fapl) {
  H5AC_cache_config_t config = {};
  config.version = H5AC__CURR_CACHE_CONFIG_VERSION;
  if (H5Pget_mdc_config(fapl, &config) < 0) return;
  config.set_initial_size = true;
  config.initial_size = 1 << 20;
  config.min_size = 1 << 20;
  config.max_size = 4 << 20;
  H5Pset_mdc_config(fapl, &config);
}

class Hdf5StoreWriter final : public StoreWriter {
 public:
  Hdf5StoreWriter(const std::string& path, const StoreMetadata& meta) : path_(path), meta_(meta) {
    Hdf5Lock lock(hdf5Mutex());
    initializeHdf5();
    Handle fapl(H5Pcreate(H5P_FILE_ACCESS), H5Pclose);
    H5Pset_libver_bounds(fapl.get(), H5F_LIBVER_LATEST, H5F_LIBVER_LATEST);
    limitMetadataCache(fapl.get());
    file_ = Handle(H5Fcreate(path.c_str(), H5F_ACC_EXCL, H5P_DEFAULT, fapl.get()), H5Fclose);
    if (!file_.valid())
      throw OutputError("cannot create the store file", path,
                        "check that the folder exists and is writable");
    writeRootAttributes();
    Handle levelsGroup(H5Gcreate2(file_.get(), "/levels", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT),
                       H5Gclose);
    levels_.resize(meta_.levels.size());
    for (std::size_t level = 0; level < meta_.levels.size(); ++level)
      createLevel(static_cast<int>(level));
    const hsize_t progressDims[2] = {meta_.levels.size(), 3};
    Handle space(H5Screate_simple(2, progressDims, nullptr), H5Sclose);
    progressSet_ = Handle(H5Dcreate2(file_.get(), "/progress", H5T_STD_I64LE, space.get(),
                                     H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT),
                          H5Dclose);
    progress_.assign(meta_.levels.size(), LevelProgress{});
    writeProgress();
    check(H5Fstart_swmr_write(file_.get()), "cannot start SWMR writing");
  }

  ~Hdf5StoreWriter() override {
    Hdf5Lock lock(hdf5Mutex());
    for (auto& level : levels_) {
      for (auto& set : level.fields) set.reset();
      level.index.reset();
      level.empty.reset();
    }
    progressSet_.reset();
    file_.reset();
  }

  void writeBrick(int level, const EncodedBrick& brick) override {
    Hdf5Lock lock(hdf5Mutex());
    KINVIS_CHECK(!isPartitioned(meta_, level));
    Level& target = levels_.at(static_cast<std::size_t>(level));
    for (Field field : kAllFields) {
      const auto& chunk = brick.chunks[static_cast<int>(field)];
      const auto offset = chunkOffset(brick.brick, meta_.brickSize, field);
      check(H5Dwrite_chunk(target.fields[static_cast<int>(field)].get(), H5P_DEFAULT, 0,
                           offset.data(), chunk.size(), chunk.data()),
            "cannot write a brick");
    }
    target.pendingIndex.push_back(brick.record);
  }

  void appendBrickRecord(int level, const BrickRecord& record) override {
    KINVIS_CHECK(isPartitioned(meta_, level));
    levels_.at(static_cast<std::size_t>(level)).pendingIndex.push_back(record);
  }

  void appendEmptyRun(int level, const EmptyRun& run) override {
    levels_.at(static_cast<std::size_t>(level)).pendingEmpty.push_back(run);
  }

  void commit(int level, std::int64_t tilesDone) override {
    Hdf5Lock lock(hdf5Mutex());
    Level& target = levels_.at(static_cast<std::size_t>(level));
    LevelProgress& progress = progress_.at(static_cast<std::size_t>(level));
    for (const BrickRecord& row : target.pendingIndex) target.indexChecksum.add(row);
    for (const EmptyRun& run : target.pendingEmpty) target.emptyChecksum.add(run);
    progress.indexRows +=
        appendRows(target.index.get(), indexRowType().get(), target.pendingIndex.data(),
                   target.pendingIndex.size(), progress.indexRows);
    progress.emptyRows +=
        appendRows(target.empty.get(), emptyRowType().get(), target.pendingEmpty.data(),
                   target.pendingEmpty.size(), progress.emptyRows);
    target.pendingIndex.clear();
    target.pendingEmpty.clear();
    // Data and tables first, then the progress record that vouches for them.
    check(H5Fflush(file_.get(), H5F_SCOPE_GLOBAL), "cannot flush the store");
    progress.tilesDone = tilesDone;
    writeProgress();
    check(H5Fflush(file_.get(), H5F_SCOPE_GLOBAL), "cannot flush the store");
  }

  LevelProgress progress(int level) const override {
    return progress_.at(static_cast<std::size_t>(level));
  }

  std::vector<LevelProgress> salvage(const std::string& interruptedPath) override;

  void recordPartitions(const std::vector<Partition>& partitions) override {
    KINVIS_CHECK(partitions.size() == meta_.partitions.size());
    meta_.partitions = partitions;
  }

  void finish(double valueMin, double valueMax) override {
    Hdf5Lock lock(hdf5Mutex());
    for (std::size_t level = 0; level < levels_.size(); ++level)
      KINVIS_CHECK(levels_[level].pendingIndex.empty() && levels_[level].pendingEmpty.empty());
    for (auto& level : levels_) {
      for (auto& set : level.fields) set.reset();
      level.index.reset();
      level.empty.reset();
    }
    progressSet_.reset();
    check(H5Fclose(file_.get()), "cannot close the store");
    file_ = Handle();
    // Attributes cannot change under SWMR, so the completion mark is set after reopening.
    Handle fapl(H5Pcreate(H5P_FILE_ACCESS), H5Pclose);
    H5Pset_libver_bounds(fapl.get(), H5F_LIBVER_LATEST, H5F_LIBVER_LATEST);
    Handle file(H5Fopen(path_.c_str(), H5F_ACC_RDWR, fapl.get()), H5Fclose);
    if (!file.valid()) throw OutputError("cannot reopen the store to finish it", path_);
    Handle attribute(H5Aopen(file.get(), "complete", H5P_DEFAULT), H5Aclose);
    const std::int64_t one = 1;
    Handle rangeAttribute(H5Aopen(file.get(), "value_range", H5P_DEFAULT), H5Aclose);
    const double range[2] = {valueMin, valueMax};
    check(H5Awrite(rangeAttribute.get(), H5T_NATIVE_DOUBLE, range), "cannot record the range");
    // Issue 13: the index rows' own fields and the JSON attributes had no checksum, so a
    // changed gradient_scale or a "parameters" of "{" passed info --verify.
    if (!meta_.partitions.empty()) {
      check(H5Adelete(file.get(), "partitions"), "cannot record the partitions");
      writeStringAttribute(file.get(), "partitions", partitionsToJson(meta_.partitions));
    }
    writeIntAttribute(file.get(), "metadata_crc32", metadataChecksum(meta_));
    for (std::size_t level = 0; level < levels_.size(); ++level) {
      const std::string name = levelGroupName(static_cast<int>(level));
      Handle group(H5Gopen2(file.get(), name.c_str(), H5P_DEFAULT), H5Gclose);
      if (!group.valid()) throw OutputError("cannot reopen " + name + " to finish it", path_);
      writeIntAttribute(group.get(), "index_crc32", levels_[level].indexChecksum.value());
      writeIntAttribute(group.get(), "empty_crc32", levels_[level].emptyChecksum.value());
    }
    check(H5Awrite(attribute.get(), H5T_NATIVE_INT64, &one), "cannot mark the store complete");
  }

 private:
  struct Level {
    std::array<Handle, kFieldCount> fields;
    Handle index, empty;
    std::vector<BrickRecord> pendingIndex;
    std::vector<EmptyRun> pendingEmpty;
    // Of the rows and runs committed so far (a resumed store's salvaged ones included).
    RecordChecksum indexChecksum, emptyChecksum;
  };

  void check(herr_t status, const char* what) const {
    if (status < 0) throw OutputError(what, path_, "is the disk full?");
  }

  void writeRootAttributes() {
    const hid_t root = file_.get();
    writeStringAttribute(root, "format", kFormatName);
    writeIntAttribute(root, "format_version", meta_.formatVersion);
    writeStringAttribute(root, "kinvis_version", meta_.kinvisVersion);
    writeStringAttribute(root, "source", meta_.source.description);
    writeStringAttribute(root, "source_type", std::string(scalarTypeName(meta_.source.type)));
    writeStringAttribute(root, "scalar_type", std::string(scalarTypeName(meta_.scalarType)));
    writeIndex3Attribute(root, "dims", meta_.source.dims);
    writeVec3Attribute(root, "spacing", meta_.source.spacing);
    writeVec3Attribute(root, "origin", meta_.source.origin);
    if (!meta_.source.upAxis.empty()) writeStringAttribute(root, "up_axis", meta_.source.upAxis);
    writeIntAttribute(root, "brick_size", meta_.brickSize);
    writeIntAttribute(root, "level_count", static_cast<std::int64_t>(meta_.levels.size()));
    const double range[2] = {meta_.valueMin, meta_.valueMax};
    writeArrayAttribute(root, "value_range", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, range, 2);
    writeStringAttribute(root, "transfer_function", meta_.transferFunction);
    writeStringAttribute(root, "parameters", meta_.parameters);
    meta_.compressionJson = metadataJsonOfCompression(meta_.compression);
    writeStringAttribute(root, "compression", meta_.compressionJson);
    if (!meta_.partitions.empty())
      writeStringAttribute(root, "partitions", partitionsToJson(meta_.partitions));
    if (meta_.partitionIndex >= 0) {
      writeIntAttribute(root, "partition", meta_.partitionIndex);
      const std::int64_t keys[2] = {static_cast<std::int64_t>(meta_.partitionKeys.first),
                                    static_cast<std::int64_t>(meta_.partitionKeys.second)};
      writeArrayAttribute(root, "partition_keys", H5T_STD_I64LE, H5T_NATIVE_INT64, keys, 2);
    }
    writeIntAttribute(root, "complete", 0);
  }

  void createLevel(int level) {
    const LevelGeometry& geometry = meta_.levels[static_cast<std::size_t>(level)];
    Handle group(H5Gcreate2(file_.get(), levelGroupName(level).c_str(), H5P_DEFAULT, H5P_DEFAULT,
                            H5P_DEFAULT),
                 H5Gclose);
    writeIndex3Attribute(group.get(), "dims", geometry.dims);
    writeVec3Attribute(group.get(), "spacing", geometry.spacing);
    writeVec3Attribute(group.get(), "origin", geometry.origin);
    writeIndex3Attribute(group.get(), "bricks", geometry.bricks);
    writeArrayAttribute(group.get(), "curvature_length", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE,
                        &geometry.curvatureLength, 0);
    Level& target = levels_[static_cast<std::size_t>(level)];
    const auto b = static_cast<hsize_t>(meta_.brickSize);
    // A partitioned level's chunks are in its partition files.
    for (Field field : kAllFields) {
      if (isPartitioned(meta_, level)) break;
      const int components = fieldComponents(field, meta_.formatVersion);
      std::vector<hsize_t> dims = {static_cast<hsize_t>(geometry.bricks.z) * b,
                                   static_cast<hsize_t>(geometry.bricks.y) * b,
                                   static_cast<hsize_t>(geometry.bricks.x) * b};
      std::vector<hsize_t> chunk = {b, b, b};
      if (components > 1) {
        dims.push_back(static_cast<hsize_t>(components));
        chunk.push_back(static_cast<hsize_t>(components));
      }
      Handle space(H5Screate_simple(static_cast<int>(dims.size()), dims.data(), nullptr), H5Sclose);
      Handle dcpl(H5Pcreate(H5P_DATASET_CREATE), H5Pclose);
      H5Pset_chunk(dcpl.get(), static_cast<int>(chunk.size()), chunk.data());
      H5Pset_fill_time(dcpl.get(), H5D_FILL_TIME_NEVER);
      const std::size_t componentBytes = fieldComponentBytes(field, meta_);
      // The standard cd_values of the Blosc filter: filter revision, Blosc format version,
      // type size, chunk bytes, clevel, shuffle, compressor.
      const unsigned cdValues[7] = {
          2u,
          static_cast<unsigned>(BLOSC_VERSION_FORMAT),
          static_cast<unsigned>(componentBytes),
          static_cast<unsigned>(b * b * b * static_cast<hsize_t>(components) * componentBytes),
          static_cast<unsigned>(meta_.compression.level),
          meta_.compression.shuffle ? 1u : 0u,
          static_cast<unsigned>(meta_.compression.compressor)};
      check(H5Pset_filter(dcpl.get(), kBloscFilter, H5Z_FLAG_MANDATORY, 7, cdValues),
            "cannot set the Blosc filter");
      Handle dapl(H5Pcreate(H5P_DATASET_ACCESS), H5Pclose);
      H5Pset_chunk_cache(dapl.get(), 0, 0, 1.0);
      target.fields[static_cast<int>(field)] = Handle(
          H5Dcreate2(group.get(), fieldName(field), fileTypeOfField(field, scalarFileType(meta_)),
                     space.get(), H5P_DEFAULT, dcpl.get(), dapl.get()),
          H5Dclose);
      if (!target.fields[static_cast<int>(field)].valid())
        throw OutputError(std::string("cannot create dataset ") + fieldName(field), path_);
    }
    const hsize_t chunkRows =
        std::min<hsize_t>(kIndexChunkRows, static_cast<hsize_t>(geometry.bricks.volume()));
    target.index = createTable(group.get(), "index", indexRowType().get(), chunkRows);
    target.empty = createTable(group.get(), "empty", emptyRowType().get(), chunkRows);
  }

  Handle createTable(hid_t group, const char* name, hid_t rowType, hsize_t chunkRows) {
    const hsize_t zero = 0, unlimited = H5S_UNLIMITED;
    Handle space(H5Screate_simple(1, &zero, &unlimited), H5Sclose);
    Handle dcpl(H5Pcreate(H5P_DATASET_CREATE), H5Pclose);
    H5Pset_chunk(dcpl.get(), 1, &chunkRows);
    // Rows are appended, never reread: a cache of two chunks is all the writer needs.
    Handle dapl(H5Pcreate(H5P_DATASET_ACCESS), H5Pclose);
    H5Pset_chunk_cache(dapl.get(), 11, 2 * kIndexChunkRows * sizeof(BrickRecord), 1.0);
    Handle set(H5Dcreate2(group, name, rowType, space.get(), H5P_DEFAULT, dcpl.get(), dapl.get()),
               H5Dclose);
    if (!set.valid()) throw OutputError(std::string("cannot create table ") + name, path_);
    return set;
  }

  std::int64_t appendRows(hid_t set, hid_t rowType, const void* rows, std::size_t count,
                          std::int64_t existing) {
    if (count == 0) return 0;
    const hsize_t newSize = static_cast<hsize_t>(existing) + count;
    check(H5Dset_extent(set, &newSize), "cannot grow the brick index");
    Handle fileSpace(H5Dget_space(set), H5Sclose);
    const hsize_t start = static_cast<hsize_t>(existing), rowCount = count;
    H5Sselect_hyperslab(fileSpace.get(), H5S_SELECT_SET, &start, nullptr, &rowCount, nullptr);
    Handle memSpace(H5Screate_simple(1, &rowCount, nullptr), H5Sclose);
    check(H5Dwrite(set, rowType, memSpace.get(), fileSpace.get(), H5P_DEFAULT, rows),
          "cannot write the brick index");
    return static_cast<std::int64_t>(count);
  }

  void writeProgress() {
    std::vector<std::int64_t> values;
    for (const LevelProgress& p : progress_) {
      values.push_back(p.tilesDone);
      values.push_back(p.indexRows);
      values.push_back(p.emptyRows);
    }
    check(H5Dwrite(progressSet_.get(), H5T_NATIVE_INT64, H5S_ALL, H5S_ALL, H5P_DEFAULT,
                   values.data()),
          "cannot record progress");
  }

  std::string path_;
  StoreMetadata meta_;
  Handle file_;
  Handle progressSet_;
  std::vector<Level> levels_;
  std::vector<LevelProgress> progress_;
};

// --- reader ---------------------------------------------------------------------------------

class Hdf5StoreReader final : public StoreReader {
 public:
  // An interrupted store, or a store read only for its metadata and tables (`interrupted`), and a
  // partition (`asPartition`) do not open partitions of their own.
  Hdf5StoreReader(const std::string& path, bool interrupted, bool asPartition = false)
      : path_(path), openItsPartitions_(!interrupted && !asPartition) {
    Hdf5Lock lock(hdf5Mutex());
    initializeHdf5();
    if (!std::filesystem::exists(path)) throw InputError("no such file", path);
    if (H5Fis_hdf5(path.c_str()) <= 0)
      throw InputError("not an HDF5 file, so not a kinvis store", path);
    Handle fapl(H5Pcreate(H5P_FILE_ACCESS), H5Pclose);
    // Issue 13: a SWMR reader retries a metadata block whose checksum fails, sleeping twice as
    // long each time (HDF5 1.10: 100 attempts by default, which never ends), because a live
    // writer may be halfway through it. No writer shares a kinvis store with its reader, so a
    // failed checksum is damage: a few attempts, well under a second in all, then fail.
    H5Pset_metadata_read_attempts(fapl.get(), kMetadataReadAttempts);
    const unsigned flags = interrupted ? (H5F_ACC_RDONLY | H5F_ACC_SWMR_READ) : H5F_ACC_RDONLY;
    file_ = Handle(H5Fopen(path.c_str(), flags, fapl.get()), H5Fclose);
    // HDF5 refuses a plain open of a file whose SWMR writer died; opened as a SWMR reader it
    // reads, and its `complete` attribute then says it is unfinished.
    if (!file_.valid() && !interrupted)
      file_ =
          Handle(H5Fopen(path.c_str(), H5F_ACC_RDONLY | H5F_ACC_SWMR_READ, fapl.get()), H5Fclose);
    if (!file_.valid()) throw InputError("cannot open the store (damaged HDF5 file?)", path);
    readMetadata();
  }

  ~Hdf5StoreReader() override {
    Hdf5Lock lock(hdf5Mutex());
    levels_.clear();
    file_.reset();
  }

  const StoreMetadata& metadata() const override { return meta_; }
  bool complete() const override { return complete_; }
  LevelProgress progress(int level) const override {
    return progress_.at(static_cast<std::size_t>(level));
  }

  std::int64_t indexRows(int level) const override {
    Hdf5Lock lock(hdf5Mutex());
    return rowsOf(levelAt(level).index.get());
  }

  std::vector<BrickRecord> readIndex(int level, std::int64_t firstRow,
                                     std::int64_t rowCount) const override {
    Hdf5Lock lock(hdf5Mutex());
    std::vector<BrickRecord> records(static_cast<std::size_t>(rowCount));
    readRows(levelAt(level).index.get(), indexRowType().get(), firstRow, rowCount, records.data());
    checkIndexRows(level, firstRow, records);
    return records;
  }

  // Issue 13: an index row is input like any other. A key outside the level's grid reached
  // HDF5's chunk calls (a SIGSEGV inside H5Dget_chunk_storage_size), so every row is checked
  // before anything uses it: its key inside the grid and above the row before, its ranges
  // finite and ordered, its chunk sizes within what a brick can compress to.
  void checkIndexRows(int level, std::int64_t firstRow,
                      const std::vector<BrickRecord>& rows) const {
    const LevelGeometry& geometry = meta_.levels.at(static_cast<std::size_t>(level));
    const auto bricks = static_cast<std::uint64_t>(geometry.bricks.x) *
                        static_cast<std::uint64_t>(geometry.bricks.y) *
                        static_cast<std::uint64_t>(geometry.bricks.z);
    const auto samples = static_cast<std::uint64_t>(meta_.brickSize) * meta_.brickSize *
                         static_cast<std::uint64_t>(meta_.brickSize);
    // Blosc never grows data by more than its header and a little per block.
    const std::uint64_t largestChunk = samples * 3 * 4 + 65536;
    for (std::size_t r = 0; r < rows.size(); ++r) {
      const BrickRecord& row = rows[r];
      auto fail = [&](const std::string& problem) {
        throw InputError("level " + std::to_string(level) + ", index row " +
                             std::to_string(firstRow + static_cast<std::int64_t>(r)) + ": " +
                             problem,
                         path_, "the store is damaged; preprocess the volume again");
      };
      if (row.key >= bricks)
        fail("brick key " + std::to_string(row.key) + " is outside the level's " +
             std::to_string(bricks) + " bricks");
      if (r > 0 && row.key <= rows[r - 1].key) fail("the brick keys are not in increasing order");
      if (!std::isfinite(row.scalarMin) || !std::isfinite(row.scalarMax) ||
          row.scalarMin > row.scalarMax)
        fail("the scalar range is not finite and ordered");
      if (!(row.opacityMax >= 0 && row.opacityMax <= 1)) fail("opacity_max is outside [0, 1]");
      if (!(row.gradientScale >= 0) || !std::isfinite(row.gradientScale))
        fail("gradient_scale is negative or not finite");
      for (std::uint32_t bytes : row.bytes)
        if (bytes > largestChunk)
          fail("a chunk size of " + std::to_string(bytes) + " bytes is more than a brick can take");
    }
  }

  std::vector<EmptyRun> readEmptyRuns(int level) const override {
    Hdf5Lock lock(hdf5Mutex());
    const hid_t set = levelAt(level).empty.get();
    std::vector<EmptyRun> runs(static_cast<std::size_t>(rowsOf(set)));
    readRows(set, emptyRowType().get(), 0, static_cast<std::int64_t>(runs.size()), runs.data());
    const Index3 grid = meta_.levels.at(static_cast<std::size_t>(level)).bricks;
    const auto bricks = static_cast<std::uint64_t>(grid.x) * static_cast<std::uint64_t>(grid.y) *
                        static_cast<std::uint64_t>(grid.z);
    for (std::size_t r = 0; r < runs.size(); ++r)
      if (runs[r].firstKey >= bricks || runs[r].count > bricks - runs[r].firstKey)
        throw InputError("level " + std::to_string(level) + ", empty run " + std::to_string(r) +
                             ": bricks outside the level's " + std::to_string(bricks),
                         path_, "the store is damaged; preprocess the volume again");
    return runs;
  }

  std::optional<BrickRecord> findBrick(int level, Index3 brick) const override {
    const std::uint64_t key =
        brickKey(brick, meta_.levels.at(static_cast<std::size_t>(level)).bricks);
    std::int64_t low = 0, high = indexRows(level);
    while (low < high) {
      const std::int64_t middle = low + (high - low) / 2;
      const BrickRecord record = readIndex(level, middle, 1)[0];
      if (record.key == key) return record;
      if (record.key < key)
        low = middle + 1;
      else
        high = middle;
    }
    return std::nullopt;
  }

  std::vector<unsigned char> readChunk(int level, Field field, Index3 brick) const override {
    if (const auto& partitions = levelAt(level).partitions; !partitions.empty()) {
      const std::uint64_t key =
          brickKey(brick, meta_.levels.at(static_cast<std::size_t>(level)).bricks);
      const auto after = std::upper_bound(
          partitions.begin(), partitions.end(), key,
          [](std::uint64_t k, const PartitionFile& partition) { return k < partition.firstKey; });
      if (after == partitions.begin() || key >= std::prev(after)->endKey) return {};
      return std::prev(after)->reader->readChunk(level, field, brick);
    }
    Hdf5Lock lock(hdf5Mutex());
    const hid_t set = levelAt(level).fields[static_cast<int>(field)].get();
    const auto offset = chunkOffset(brick, meta_.brickSize, field);
    hsize_t bytes = 0;
    if (H5Dget_chunk_storage_size(set, offset.data(), &bytes) < 0 || bytes == 0) return {};
    std::vector<unsigned char> chunk(bytes);
    std::uint32_t filters = 0;
    if (H5Dread_chunk(set, H5P_DEFAULT, offset.data(), &filters, chunk.data()) < 0) return {};
    return chunk;
  }

  ChunkStatus verifyChunk(int level, const BrickRecord& record, Field field) const override {
    const Index3 brick =
        brickFromKey(record.key, meta_.levels.at(static_cast<std::size_t>(level)).bricks);
    std::vector<unsigned char> chunk;
    if (const ChunkStatus status = readCheckedChunk(level, record, brick, field, chunk);
        status != ChunkStatus::kOk)
      return status;
    BrickFields scratch;
    return decodeField(field, chunk, record, meta_, level, scratch);
  }

  ChunkStatus readBrick(int level, const BrickRecord& record, BrickFields& out) const override {
    const Index3 brick =
        brickFromKey(record.key, meta_.levels.at(static_cast<std::size_t>(level)).bricks);
    std::vector<unsigned char> chunk;
    for (Field field : kAllFields) {
      ChunkStatus status = readCheckedChunk(level, record, brick, field, chunk);
      if (status == ChunkStatus::kOk) status = decodeField(field, chunk, record, meta_, level, out);
      if (status != ChunkStatus::kOk) return status;
    }
    return ChunkStatus::kOk;
  }
  ChunkStatus readPackedBrick(int level, const BrickRecord& record,
                              PackedBrick& out) const override {
    // Every chunk read and checked first, then decoded together (decodePackedBrick writes each
    // sample once).
    const Index3 brick =
        brickFromKey(record.key, meta_.levels.at(static_cast<std::size_t>(level)).bricks);
    thread_local std::array<std::vector<unsigned char>, kFieldCount> chunks;
    for (Field field : kAllFields)
      if (const ChunkStatus status = readCheckedChunk(level, record, brick, field,
                                                      chunks[static_cast<std::size_t>(field)]);
          status != ChunkStatus::kOk)
        return status;
    return decodePackedBrick(chunks, record, meta_, level, out);
  }

 private:
  // One field's stored bytes of a brick into `chunk`, checked against the index record:
  // kCorrupt when there are none, kChecksumMismatch when their size or CRC differ.
  ChunkStatus readCheckedChunk(int level, const BrickRecord& record, Index3 brick, Field field,
                               std::vector<unsigned char>& chunk) const {
    chunk = readChunk(level, field, brick);
    if (chunk.empty()) return ChunkStatus::kCorrupt;
    const int f = static_cast<int>(field);
    if (chunk.size() != record.bytes[f] || crc32Of(chunk) != record.crc32[f])
      return ChunkStatus::kChecksumMismatch;
    return ChunkStatus::kOk;
  }

  struct PartitionFile {
    std::uint64_t firstKey = 0, endKey = 0;
    std::shared_ptr<const Hdf5StoreReader> reader;
  };
  struct Level {
    std::array<Handle, kFieldCount> fields;  // absent in a partitioned level
    Handle index, empty;
    std::vector<PartitionFile> partitions;  // in key order
  };

  const Level& levelAt(int level) const {
    KINVIS_CHECK(level >= 0 && level < static_cast<int>(levels_.size()));
    return levels_[static_cast<std::size_t>(level)];
  }

  static std::int64_t rowsOf(hid_t set) {
    Handle space(H5Dget_space(set), H5Sclose);
    hsize_t rows = 0;
    H5Sget_simple_extent_dims(space.get(), &rows, nullptr);
    return static_cast<std::int64_t>(rows);
  }

  void readRows(hid_t set, hid_t rowType, std::int64_t firstRow, std::int64_t rowCount,
                void* out) const {
    if (rowCount == 0) return;
    Handle fileSpace(H5Dget_space(set), H5Sclose);
    const hsize_t start = static_cast<hsize_t>(firstRow), count = static_cast<hsize_t>(rowCount);
    if (H5Sselect_hyperslab(fileSpace.get(), H5S_SELECT_SET, &start, nullptr, &count, nullptr) < 0)
      throw InputError("index rows out of range", path_);
    Handle memSpace(H5Screate_simple(1, &count, nullptr), H5Sclose);
    if (H5Dread(set, rowType, memSpace.get(), fileSpace.get(), H5P_DEFAULT, out) < 0)
      throw InputError("cannot read the brick index", path_);
  }

  void readMetadata() {
    const AttributeReader root{file_.get(), path_};
    if (H5Aexists(file_.get(), "format") <= 0 || root.string("format") != kFormatName)
      throw InputError("not a kinvis store (no 'format' attribute of \"kinvis-store\")", path_);
    const std::int64_t version = root.integer("format_version");
    if (version < kOldestFormatVersion || version > kPartitionedFormatVersion)
      throw InputError("store format version " + std::to_string(version) +
                           " is not supported (this kinvis reads versions " +
                           std::to_string(kOldestFormatVersion) + " to " +
                           std::to_string(kPartitionedFormatVersion) + ")",
                       path_, "preprocess the volume again with this kinvis");
    meta_.formatVersion = static_cast<int>(version);
    meta_.kinvisVersion = root.string("kinvis_version");
    meta_.source.description = root.string("source");
    const auto sourceType = parseScalarType(root.string("source_type"));
    const auto scalarType = parseScalarType(root.string("scalar_type"));
    if (!sourceType || !scalarType) throw InputError("unknown scalar type in the store", path_);
    meta_.source.type = *sourceType;
    meta_.scalarType = *scalarType;
    meta_.source.dims = root.index3("dims");
    meta_.source.spacing = root.vec3("spacing");
    meta_.source.origin = root.vec3("origin");
    if (H5Aexists(file_.get(), "up_axis") > 0) {
      meta_.source.upAxis = root.string("up_axis");
      static constexpr std::string_view kAxes[] = {"+x", "+y", "+z", "-x", "-y", "-z"};
      if (std::find(std::begin(kAxes), std::end(kAxes), meta_.source.upAxis) == std::end(kAxes))
        throw InputError(
            "the store's up_axis \"" + meta_.source.upAxis + "\" is none of +x, +y, +z, -x, -y, -z",
            path_);
    }
    meta_.brickSize = static_cast<int>(root.integer("brick_size"));
    const auto range = root.array<double>("value_range", H5T_NATIVE_DOUBLE, 2);
    meta_.valueMin = range[0];
    meta_.valueMax = range[1];
    meta_.transferFunction = root.string("transfer_function");
    meta_.parameters = root.string("parameters");
    meta_.compressionJson = root.string("compression");
    const auto compression = nlohmann::json::parse(meta_.compressionJson, nullptr, false);
    if (compression.is_object()) {
      meta_.compression.compressor = compression.value("compressor", 1);
      meta_.compression.level = compression.value("clevel", 5);
      meta_.compression.shuffle = compression.value("shuffle", true);
    }
    complete_ = root.integer("complete") == 1;
    if (version >= kPartitionedFormatVersion && H5Aexists(file_.get(), "partitions") > 0) {
      try {
        meta_.partitions = partitionsFromJson(root.string("partitions"));
      } catch (const std::exception&) {
        throw InputError("the partitions attribute is not a list of partitions", path_,
                         "the store is damaged; preprocess the volume again");
      }
    }
    if (version >= kPartitionedFormatVersion && H5Aexists(file_.get(), "partition") > 0)
      meta_.partitionIndex = static_cast<int>(root.integer("partition"));
    if (version >= kPartitionedFormatVersion && H5Aexists(file_.get(), "partition_keys") > 0) {
      const auto keys = root.array<std::int64_t>("partition_keys", H5T_NATIVE_INT64, 2);
      meta_.partitionKeys = {static_cast<std::uint64_t>(keys[0]),
                             static_cast<std::uint64_t>(keys[1])};
    }
    auto optionalCrc = [](hid_t object, const AttributeReader& reader,
                          const char* name) -> std::optional<std::uint32_t> {
      if (H5Aexists(object, name) <= 0) return std::nullopt;
      return static_cast<std::uint32_t>(reader.integer(name));
    };
    meta_.metadataCrc32 = optionalCrc(file_.get(), root, "metadata_crc32");
    const std::int64_t levelCount = root.integer("level_count");
    if (meta_.brickSize < 4 || meta_.brickSize > 512 || levelCount < 1 || levelCount > 64)
      throw InputError("implausible brick size or level count", path_);
    validateVolumeInfo(meta_.source, path_);
    for (std::int64_t level = 0; level < levelCount; ++level) {
      const std::string name = levelGroupName(static_cast<int>(level));
      Handle group(H5Gopen2(file_.get(), name.c_str(), H5P_DEFAULT), H5Gclose);
      if (!group.valid()) throw InputError("missing group " + name, path_);
      const AttributeReader attributes{group.get(), path_ + ":" + name};
      LevelGeometry geometry;
      geometry.dims = attributes.index3("dims");
      geometry.spacing = attributes.vec3("spacing");
      geometry.origin = attributes.vec3("origin");
      geometry.bricks = attributes.index3("bricks");
      geometry.curvatureLength =
          attributes.array<double>("curvature_length", H5T_NATIVE_DOUBLE, 1)[0];
      if (!(geometry.bricks == bricksForDims(geometry.dims, meta_.brickSize)))
        throw InputError("brick grid does not match the level's dimensions", path_ + ":" + name);
      for (int axis = 0; axis < 3; ++axis)
        if (geometry.dims[axis] < 1 || geometry.dims[axis] > meta_.source.dims[axis])
          throw InputError("the level's dimensions exceed the source's", path_ + ":" + name);
      try {
        validateGeometry(geometry.dims, geometry.spacing, geometry.origin, path_);
      } catch (const InputError& error) {
        throw InputError("level " + std::to_string(level) + ": " + error.problem(), path_,
                         "the store is damaged; preprocess the volume again");
      }
      if (!std::isfinite(geometry.curvatureLength) || !(geometry.curvatureLength > 0))
        throw InputError("the level's curvature_length must be positive and finite",
                         path_ + ":" + name);
      meta_.levels.push_back(geometry);
      meta_.indexCrc32.push_back(optionalCrc(group.get(), attributes, "index_crc32"));
      meta_.emptyCrc32.push_back(optionalCrc(group.get(), attributes, "empty_crc32"));
      Level opened;
      Handle dapl(H5Pcreate(H5P_DATASET_ACCESS), H5Pclose);
      H5Pset_chunk_cache(dapl.get(), 0, 0, 1.0);
      for (Field field : kAllFields) {
        if (isPartitioned(meta_, static_cast<int>(level))) break;  // in the partition files
        opened.fields[static_cast<int>(field)] =
            Handle(H5Dopen2(group.get(), fieldName(field), dapl.get()), H5Dclose);
        if (!opened.fields[static_cast<int>(field)].valid())
          throw InputError(std::string("missing dataset ") + fieldName(field), path_ + ":" + name);
      }
      opened.index = Handle(H5Dopen2(group.get(), "index", H5P_DEFAULT), H5Dclose);
      opened.empty = Handle(H5Dopen2(group.get(), "empty", H5P_DEFAULT), H5Dclose);
      if (!opened.index.valid() || !opened.empty.valid())
        throw InputError("missing brick index", path_ + ":" + name);
      levels_.push_back(std::move(opened));
    }
    Handle progressSet(H5Dopen2(file_.get(), "/progress", H5P_DEFAULT), H5Dclose);
    std::vector<std::int64_t> values(static_cast<std::size_t>(levelCount) * 3);
    if (!progressSet.valid() || H5Dread(progressSet.get(), H5T_NATIVE_INT64, H5S_ALL, H5S_ALL,
                                        H5P_DEFAULT, values.data()) < 0)
      throw InputError("cannot read the progress table", path_);
    for (std::int64_t level = 0; level < levelCount; ++level)
      progress_.push_back({values[level * 3], values[level * 3 + 1], values[level * 3 + 2]});
    if (complete_ && openItsPartitions_) openPartitions();
  }

  // A partitioned level's chunks are read from its partition files, which lie beside the store:
  // each is checked to be the complete partition the store lists, made with the same settings.
  void openPartitions() {
    const std::filesystem::path folder = std::filesystem::path(path_).parent_path();
    for (std::size_t p = 0; p < meta_.partitions.size(); ++p) {
      const Partition& partition = meta_.partitions[p];
      auto fail = [&](const std::string& problem, const std::string& hint) {
        throw InputError("partition " + std::to_string(p) + " (" + partition.file + "): " + problem,
                         path_, hint);
      };
      const std::string damaged = "the store is damaged; preprocess the volume again";
      if (partition.level < 0 || partition.level >= static_cast<int>(levels_.size()) ||
          partition.file.empty() || partition.file.find('/') != std::string::npos)
        fail("not a file name of one of the store's levels", damaged);
      const Index3 grid = meta_.levels[static_cast<std::size_t>(partition.level)].bricks;
      if (partition.firstKey >= partition.endKey ||
          partition.endKey > static_cast<std::uint64_t>(grid.volume()))
        fail("its keys are outside the level's bricks", damaged);
      std::shared_ptr<const Hdf5StoreReader> reader;
      try {
        reader = std::make_shared<const Hdf5StoreReader>((folder / partition.file).string(), false,
                                                         true);
      } catch (const InputError& error) {
        fail(error.problem(), "a partitioned store's partition files must lie beside it");
      }
      const StoreMetadata& part = reader->metadata();
      if (!part.partitions.empty())
        fail("the file lists partitions of its own", "preprocess the volume again");
      if (part.partitionIndex != static_cast<int>(p) || !reader->complete())
        fail("the file is not this store's complete partition " + std::to_string(p),
             "preprocess the volume again");
      if (part.formatVersion != meta_.formatVersion || part.brickSize != meta_.brickSize ||
          part.levels.size() != meta_.levels.size() || !(part.source.dims == meta_.source.dims) ||
          part.scalarType != meta_.scalarType || part.parameters != meta_.parameters ||
          part.transferFunction != meta_.transferFunction ||
          part.indexCrc32[static_cast<std::size_t>(partition.level)] != partition.indexCrc32)
        fail("the file belongs to another store or another run (its settings or bricks differ)",
             "preprocess the volume again");
      Level& level = levels_[static_cast<std::size_t>(partition.level)];
      if (!level.partitions.empty() && level.partitions.back().endKey > partition.firstKey)
        fail("its keys overlap, or come before, the previous partition's", damaged);
      level.partitions.push_back({partition.firstKey, partition.endKey, std::move(reader)});
    }
  }

  std::string path_;
  bool openItsPartitions_ = true;
  Handle file_;
  StoreMetadata meta_;
  bool complete_ = false;
  std::vector<Level> levels_;
  std::vector<LevelProgress> progress_;
};

std::vector<LevelProgress> Hdf5StoreWriter::salvage(const std::string& interruptedPath) {
  Hdf5StoreReader old(interruptedPath, true);
  const StoreMetadata& oldMeta = old.metadata();
  if (oldMeta.formatVersion != meta_.formatVersion)
    throw InputError("the interrupted store is of format version " +
                         std::to_string(oldMeta.formatVersion) + ", and this kinvis writes " +
                         std::to_string(meta_.formatVersion),
                     interruptedPath, "run again with {force} instead of {resume} to start over");
  if (oldMeta.levels.size() != meta_.levels.size() || oldMeta.brickSize != meta_.brickSize ||
      !(oldMeta.source.dims == meta_.source.dims) || oldMeta.parameters != meta_.parameters ||
      oldMeta.transferFunction != meta_.transferFunction ||
      oldMeta.compression.compressor != meta_.compression.compressor ||
      oldMeta.compression.level != meta_.compression.level ||
      oldMeta.compression.shuffle != meta_.compression.shuffle ||
      oldMeta.scalarType != meta_.scalarType || oldMeta.partitionIndex != meta_.partitionIndex ||
      oldMeta.partitionKeys != meta_.partitionKeys ||
      !samePartitionLayout(oldMeta.partitions, meta_.partitions))
    throw InputError("the interrupted store was made with other settings", interruptedPath,
                     "run again with the same options, or without {resume}");
  for (std::size_t level = 0; level < meta_.levels.size(); ++level) {
    const LevelProgress done = old.progress(static_cast<int>(level));
    constexpr std::int64_t kBatch = 1024;
    for (std::int64_t row = 0; row < done.indexRows; row += kBatch) {
      const auto records =
          old.readIndex(static_cast<int>(level), row, std::min(kBatch, done.indexRows - row));
      for (const BrickRecord& record : records) {
        if (isPartitioned(meta_, static_cast<int>(level))) {
          appendBrickRecord(static_cast<int>(level), record);
          continue;
        }
        EncodedBrick brick;
        brick.brick = brickFromKey(record.key, meta_.levels[level].bricks);
        brick.record = record;
        for (Field field : kAllFields) {
          brick.chunks[static_cast<int>(field)] =
              old.readChunk(static_cast<int>(level), field, brick.brick);
          if (brick.chunks[static_cast<int>(field)].size() != record.bytes[static_cast<int>(field)])
            throw InputError("a committed brick is missing from the interrupted store",
                             interruptedPath, "run again without {resume}");
        }
        writeBrick(static_cast<int>(level), brick);
      }
    }
    const auto runs = old.readEmptyRuns(static_cast<int>(level));
    const auto committedRuns =
        static_cast<std::size_t>(std::min<std::int64_t>(done.emptyRows, std::ssize(runs)));
    levels_[level].pendingEmpty.insert(levels_[level].pendingEmpty.end(), runs.begin(),
                                       runs.begin() + static_cast<std::ptrdiff_t>(committedRuns));
    commit(static_cast<int>(level), done.tilesDone);
  }
  return progress_;
}

}  // namespace

std::unique_ptr<StoreWriter> StoreWriter::create(const std::string& path,
                                                 const StoreMetadata& meta) {
  return std::make_unique<Hdf5StoreWriter>(path, meta);
}

std::unique_ptr<StoreReader> StoreReader::open(const std::string& path) {
  auto reader = std::make_unique<Hdf5StoreReader>(path, false);
  if (const int partition = reader->metadata().partitionIndex; partition >= 0)
    throw InputError("this file is partition " + std::to_string(partition) +
                         " of a partitioned store, not a store by itself",
                     path,
                     "open the store it belongs to: the file named without \".part-" +
                         std::to_string(partition) + "\"");
  if (!reader->complete())
    throw InputError("the store is incomplete (its preprocessing was interrupted)", path,
                     "finish it with kinvis preprocess {resume}");
  return reader;
}

std::unique_ptr<StoreReader> StoreReader::openInterrupted(const std::string& path) {
  return std::make_unique<Hdf5StoreReader>(path, true);
}

}  // namespace kinvis::store
