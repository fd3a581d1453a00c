# runtime/render/: from particles to what a frame shows, without GL: settings and presets,
# colours, the camera, the animation and a volume's context. render/gl/ draws it.
file(GLOB render_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
kinvis_library(kinvis_render
  SOURCES ${render_sources}
  PUBLIC kinvis_particles kinvis_base kinvis_formats TBB::tbb
  PRIVATE nlohmann_json::nlohmann_json OpenVDB::openvdb)
file(GLOB preset_files CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/presets/*.json)
kinvis_embed_files(kinvis_render OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/embedded_presets.cpp
                   HEADER runtime/render/embedded_presets.h LOOKUP embeddedPresetFile
                   NAMES embeddedPresetFiles FILES ${preset_files})
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/gl/CMakeLists.txt)
  add_subdirectory(gl)
endif()
