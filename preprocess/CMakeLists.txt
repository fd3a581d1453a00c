# preprocess/: volume -> store.
file(GLOB KINVIS_PREPROCESS_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
kinvis_library(kinvis_preprocess
  SOURCES ${KINVIS_PREPROCESS_SOURCES}
  PUBLIC kinvis_formats kinvis_base
  PRIVATE TBB::tbb nlohmann_json::nlohmann_json)
# Field computation is the preprocessing hot path: -O3 vectorises the stencils, and without
# errno and trapping semantics (results stay IEEE: no reassociation) GCC if-converts the
# branch-free curvature loop into SIMD selects.
set_source_files_properties(fields.cpp downsample.cpp PROPERTIES COMPILE_OPTIONS
  "-O3;-fno-math-errno;-fno-trapping-math")
