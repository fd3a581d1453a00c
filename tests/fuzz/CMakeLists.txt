# The fuzz targets (README.md). In the normal build: the replay of tests/fuzz/corpus and
# tests/fuzz/regressions and the seed tests (tests/CMakeLists.txt). With KINVIS_FUZZ (the
# `fuzz` preset, clang): one libFuzzer executable per target, all built by `--target fuzz`.
set(KINVIS_FUZZ_TARGETS raw nrrd metaimage inr inr_gz nifti nifti_gz tiff hdf5_volume vdb mesh_obj
    mesh_off mesh_ply mesh_stl store)
set(KINVIS_FUZZ_TARGETS ${KINVIS_FUZZ_TARGETS} PARENT_SCOPE)

add_library(kinvis_fuzz_targets STATIC fuzz_targets.cpp)
target_include_directories(kinvis_fuzz_targets PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(kinvis_fuzz_targets PUBLIC kinvis_options kinvis_formats
                      PRIVATE kinvis_warnings HDF5::HDF5)

if(KINVIS_FUZZ)
  set(executables)
  foreach(target IN LISTS KINVIS_FUZZ_TARGETS)
    add_executable(fuzz_${target} fuzz_main.cpp)
    target_compile_definitions(fuzz_${target} PRIVATE KINVIS_FUZZ_TARGET="${target}")
    target_link_libraries(fuzz_${target} PRIVATE kinvis_fuzz_targets kinvis_warnings)
    target_link_options(fuzz_${target} PRIVATE -fsanitize=fuzzer)
    list(APPEND executables fuzz_${target})
  endforeach()
  add_custom_target(fuzz DEPENDS ${executables})
else()
  add_executable(kinvis_fuzz_replay replay_main.cpp)
  target_link_libraries(kinvis_fuzz_replay PRIVATE kinvis_fuzz_targets kinvis_warnings)
endif()
