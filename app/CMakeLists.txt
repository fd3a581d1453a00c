# The one executable. CLI11 is confined to main.cpp; each subcommand has its own file.
add_executable(kinvis main.cpp preprocess_command.cpp info_command.cpp generate_command.cpp
                      render_command.cpp bench_command.cpp view_command.cpp)
target_link_libraries(kinvis PRIVATE kinvis_preprocess kinvis_view kinvis_gl kinvis_render kinvis_formats kinvis_base
                      CLI11::CLI11 nlohmann_json::nlohmann_json kinvis_warnings)
