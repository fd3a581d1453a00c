# runtime/render/gl/: the OpenGL side of rendering (a headless EGL context, shader programs and the
# renderer). It is the only place that includes GL or EGL headers; everything it draws is
# described by runtime/render/frame_scene.h, which is filled without GL.
file(GLOB gl_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
kinvis_library(kinvis_gl
  SOURCES ${gl_sources}
  PUBLIC kinvis_render kinvis_formats
  PRIVATE PkgConfig::EPOXY PkgConfig::EGL)

# shaders/*.glsl embedded at build time; editing one regenerates and rebuilds.
file(GLOB shader_files CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/shaders/*.glsl)
kinvis_embed_files(kinvis_gl OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/shader_sources.cpp
                   HEADER runtime/render/gl/shader_sources.h LOOKUP shaderSource NAMES shaderNames
                   FILES ${shader_files})
