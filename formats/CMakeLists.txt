# formats/: bytes on disk <-> typed data. OpenVDB is confined to vdb_volume.cpp, assimp to
# mesh_reader.cpp, libpng to png_image.cpp, libtiff to tiff_volume.cpp.
file(GLOB KINVIS_FORMATS_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
kinvis_library(kinvis_formats
  SOURCES ${KINVIS_FORMATS_SOURCES}
  PUBLIC kinvis_base
  PRIVATE HDF5::HDF5 PkgConfig::BLOSC ZLIB::ZLIB OpenVDB::openvdb TBB::tbb
          nlohmann_json::nlohmann_json assimp::assimp PNG::PNG TIFF::TIFF)
target_include_directories(kinvis_formats PRIVATE ${HDF5_INCLUDE_DIRS})
# The brick codec and the raw reader's voxel conversion (every voxel, twice with the range
# scan) are on the preprocessing hot path; -O3 lets GCC vectorise their loops.
set_source_files_properties(brick_codec.cpp raw_volume.cpp PROPERTIES COMPILE_OPTIONS
  "-O3;-fno-math-errno;-fno-trapping-math")
