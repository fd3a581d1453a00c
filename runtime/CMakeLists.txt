# runtime/: store or mesh -> particles -> pixels. kinvis_runtime is the CPU part (meshes,
# curvature, particles, their rules and colours, the brick cache) and never includes GL, so it
# tests anywhere; runtime/gl/ holds the OpenGL renderer and the headless context. OpenVDB is
# confined to volume_context.cpp (isosurface extraction).
file(GLOB runtime_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
kinvis_library(kinvis_runtime
  SOURCES ${runtime_sources}
  PUBLIC kinvis_base kinvis_formats TBB::tbb
  PRIVATE nlohmann_json::nlohmann_json OpenVDB::openvdb)
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/gl/CMakeLists.txt)
  add_subdirectory(gl)
endif()
file(GLOB preset_files CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/presets/*.json)
kinvis_embed_files(kinvis_runtime OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/embedded_presets.cpp
                   HEADER runtime/embedded_presets.h LOOKUP embeddedPresetFile
                   NAMES embeddedPresetFiles FILES ${preset_files})
# The simulation step runs over every particle: -O3 and no errno/trapping let GCC vectorise
# the neighbour pass (packed square roots) and inline square roots elsewhere. None of these
# changes a floating-point result.
set_source_files_properties(neighbor_sums.cpp neighbor_grid.cpp mesh_particles.cpp
  particle_rules.cpp surface_walk.cpp surface_mesh.cpp face_curvature_table.cpp volume_sampler.cpp
  volume_particles.cpp
  PROPERTIES COMPILE_OPTIONS "-O3;-fno-math-errno;-fno-trapping-math")
