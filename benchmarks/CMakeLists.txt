# Benchmarks live in benchmarks/ and record their figures in benchmarks/README.md.
find_package(benchmark CONFIG REQUIRED)
add_executable(kinvis_mesh_bench mesh_particles_bench.cpp)
target_link_libraries(kinvis_mesh_bench PRIVATE kinvis_gl kinvis_render benchmark::benchmark
                      kinvis_warnings)
add_executable(kinvis_draw_bench draw_bench.cpp)
target_link_libraries(kinvis_draw_bench PRIVATE kinvis_gl kinvis_render benchmark::benchmark
                      kinvis_warnings)
add_executable(kinvis_volume_bench volume_step_bench.cpp)
target_link_libraries(kinvis_volume_bench PRIVATE kinvis_render benchmark::benchmark
                      kinvis_warnings)
add_executable(kinvis_decode_reference decode_reference.c)
target_link_libraries(kinvis_decode_reference PRIVATE HDF5::HDF5 PkgConfig::BLOSC ZLIB::ZLIB)
