# runtime/: store or mesh -> particles -> pixels. kinvis_runtime is the CPU part (meshes,
# curvature, particles, their rules and colours) and never includes GL, so it tests anywhere;
# runtime/gl/ holds the OpenGL renderer and the headless context.
file(GLOB runtime_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
kinvis_library(kinvis_runtime
  SOURCES ${runtime_sources}
  PUBLIC kinvis_base kinvis_formats TBB::tbb
  PRIVATE nlohmann_json::nlohmann_json)
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/gl/CMakeLists.txt)
  add_subdirectory(gl)
endif()
file(GLOB preset_files CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/presets/*.json)
kinvis_embed_files(kinvis_runtime OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/embedded_presets.cpp
                   HEADER runtime/embedded_presets.h LOOKUP embeddedPresetFile
                   NAMES embeddedPresetFiles FILES ${preset_files})
# The neighbour pass is most of a simulation step; -O3 and no errno/trapping let GCC vectorise
# its inner loop (packed square roots).
set_source_files_properties(neighbor_sums.cpp PROPERTIES COMPILE_OPTIONS
  "-O3;-fno-math-errno;-fno-trapping-math")
