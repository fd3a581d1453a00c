# runtime/surface/: a triangle mesh prepared for particles, its curvature and the walk over it.
file(GLOB surface_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
kinvis_library(kinvis_surface
  SOURCES ${surface_sources}
  PUBLIC kinvis_base kinvis_formats TBB::tbb)
# Sampled by every particle every step: -O3 and no errno/trapping let GCC vectorise and inline
# square roots. None of these changes a floating-point result.
set_source_files_properties(surface_walk.cpp surface_mesh.cpp face_curvature_table.cpp
  PROPERTIES COMPILE_OPTIONS "-O3;-fno-math-errno;-fno-trapping-math")
