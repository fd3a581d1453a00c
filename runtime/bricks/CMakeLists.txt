# runtime/bricks/: a store's bricks streamed within a byte budget, sampled and seeded from.
file(GLOB bricks_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
kinvis_library(kinvis_bricks
  SOURCES ${bricks_sources}
  PUBLIC kinvis_base kinvis_formats TBB::tbb)
# Every particle samples the fields every step (see runtime/surface/CMakeLists.txt).
set_source_files_properties(volume_sampler.cpp
  PROPERTIES COMPILE_OPTIONS "-O3;-fno-math-errno;-fno-trapping-math")
