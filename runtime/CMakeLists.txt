# runtime/: store or mesh -> bricks -> particles -> pixels, one library per stage. A stage links
# only the stages before it (render -> particles -> bricks, surface), so an include upwards
# fails to link, and tests/layering_test.py checks the includes themselves. Only render/gl/ and
# view/window_context.cpp include GL; OpenVDB is confined to render/volume_context.cpp
# (isosurface extraction); GLFW to view/window_context.cpp, Dear ImGui to view/.
add_subdirectory(surface)
add_subdirectory(bricks)
add_subdirectory(particles)
add_subdirectory(render)
add_subdirectory(view)
