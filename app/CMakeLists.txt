# The one executable. CLI11 is confined to cli.cpp.
add_executable(kinvis main.cpp)
target_link_libraries(kinvis PRIVATE kinvis_preprocess kinvis_formats kinvis_base
                      CLI11::CLI11 kinvis_warnings)
