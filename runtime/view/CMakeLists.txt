# runtime/view/: what `kinvis view` adds to rendering: the window (GLFW, the only file that
# includes it) with Dear ImGui over it, the panel generated from the settings table, the
# camera's mouse moves as settings, the scripted actions and the scene that applies changes.
file(GLOB view_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
kinvis_library(kinvis_view
  SOURCES ${view_sources}
  PUBLIC kinvis_gl kinvis_render kinvis_formats kinvis_base PkgConfig::IMGUI
  PRIVATE PkgConfig::GLFW PkgConfig::EPOXY ${CMAKE_DL_LIBS})
