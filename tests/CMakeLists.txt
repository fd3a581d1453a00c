# One GoogleTest binary per source folder; tests/<folder>/<module>_test.cpp mirrors
# <folder>/<module>.{h,cpp}. Run a subset with `ctest -R formats` or `--gtest_filter`.
find_package(GTest CONFIG REQUIRED)
include(GoogleTest)

if(EXISTS ${KINVIS_CGAL_DATA_ARCHIVE} AND NOT EXISTS ${KINVIS_TEST_DATA_DIR}/data/images)
  file(MAKE_DIRECTORY ${KINVIS_TEST_DATA_DIR})
  file(ARCHIVE_EXTRACT INPUT ${KINVIS_CGAL_DATA_ARCHIVE} DESTINATION ${KINVIS_TEST_DATA_DIR}
       PATTERNS data/images data/meshes)
endif()

add_library(kinvis_test_support STATIC support/test_support.cpp support/child_process.cpp
                                       support/volume_bytes.cpp)
target_include_directories(kinvis_test_support PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(kinvis_test_support PUBLIC kinvis_options kinvis_formats GTest::gtest
                      PRIVATE kinvis_warnings ZLIB::ZLIB)
target_compile_definitions(kinvis_test_support PUBLIC
  KINVIS_TEST_DATA_DIR="${KINVIS_TEST_DATA_DIR}/data"
  KINVIS_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  KINVIS_BINARY_DIR="${PROJECT_BINARY_DIR}")

# tests/<folder>/*_test.cpp -> kinvis_<folder>_tests (a '/' in folder becomes '_').
function(kinvis_test_binary folder)
  file(GLOB sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${folder}/*_test.cpp)
  if(NOT sources)
    return()
  endif()
  string(REPLACE "/" "_" name ${folder})
  set(target kinvis_${name}_tests)
  add_executable(${target} ${sources})
  target_link_libraries(${target} PRIVATE kinvis_test_support ${ARGN} GTest::gtest_main
                        kinvis_warnings)
  # The app tests run whole preprocessing jobs (memory_test preprocesses 512^3 twice).
  set(timeout 600)
  if(folder STREQUAL "app")
    set(timeout 900)
  endif()
  gtest_discover_tests(${target} DISCOVERY_MODE PRE_TEST TEST_PREFIX "${folder}."
                       PROPERTIES TIMEOUT ${timeout})
endfunction()

kinvis_test_binary(base kinvis_base)
kinvis_test_binary(formats kinvis_formats HDF5::HDF5 OpenVDB::openvdb)
kinvis_test_binary(preprocess kinvis_preprocess kinvis_formats TBB::tbb)
# Each runtime stage's tests link that stage alone (and what the fixtures need), so a stage
# that uses a later one fails to link here.
kinvis_test_binary(runtime/surface kinvis_surface)
kinvis_test_binary(runtime/bricks kinvis_bricks kinvis_preprocess)
kinvis_test_binary(runtime/particles kinvis_particles kinvis_preprocess)
kinvis_test_binary(runtime/render kinvis_render kinvis_preprocess nlohmann_json::nlohmann_json)
if(TARGET kinvis_gl)
  kinvis_test_binary(runtime/render/gl kinvis_gl)
endif()
kinvis_test_binary(runtime/view kinvis_view kinvis_preprocess)
# The fuzz targets' replay of the seed corpus and of every input a campaign found (tests/fuzz).
add_subdirectory(fuzz)
kinvis_test_binary(fuzz kinvis_fuzz_targets kinvis_preprocess HDF5::HDF5 OpenVDB::openvdb
                   TBB::tbb)
foreach(target IN LISTS KINVIS_FUZZ_TARGETS)
  add_test(NAME fuzz.${target}.Replay
           COMMAND kinvis_fuzz_replay ${target} ${CMAKE_CURRENT_SOURCE_DIR}/fuzz/corpus/${target}
                   ${CMAKE_CURRENT_SOURCE_DIR}/fuzz/regressions/${target})
  set_tests_properties(fuzz.${target}.Replay PROPERTIES TIMEOUT 300)
endforeach()
kinvis_test_binary(app kinvis_preprocess kinvis_formats HDF5::HDF5 nlohmann_json::nlohmann_json)
# The partitioned runs (app/partitioned_test.cpp) start kinvis under Open MPI's mpirun.
if(MPI_C_FOUND AND MPIEXEC_EXECUTABLE AND TARGET kinvis_app_tests)
  target_compile_definitions(kinvis_app_tests PRIVATE KINVIS_MPIEXEC="${MPIEXEC_EXECUTABLE}")
endif()
foreach(target kinvis_app_tests)
  if(TARGET ${target})
    add_dependencies(${target} kinvis)
  endif()
endforeach()

# The spec's Python example (formats/STORE.md), run with Debian's python3 (h5py, hdf5plugin)
# on the checked-in fixtures of versions 1 and 2.
if(EXISTS /usr/bin/python3)
  add_test(NAME formats.StoreSpecPythonExample
           COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/formats/store_example.py
                   ${CMAKE_CURRENT_SOURCE_DIR}/data/store-v1-torus.kvs 29 19 11)
  set_tests_properties(formats.StoreSpecPythonExample PROPERTIES
                       PASS_REGULAR_EXPRESSION "k1, k2 +0\\.371338, 0\\.106689")
  add_test(NAME formats.StoreSpecPythonExampleVersion2
           COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/formats/store_example.py
                   ${CMAKE_CURRENT_SOURCE_DIR}/data/store-v2-torus-f32.kvs 29 19 11)
  set_tests_properties(formats.StoreSpecPythonExampleVersion2 PROPERTIES
                       PASS_REGULAR_EXPRESSION "k1, k2 +0\\.371094, 0\\.103394")
  # Version 3: the brick is in the second partition file (1/r = 0.2137, 1/(R + r) = 0.0610).
  add_test(NAME formats.StoreSpecPythonExampleVersion3
           COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/formats/store_example.py
                   ${CMAKE_CURRENT_SOURCE_DIR}/data/store-v3-partitioned/torus.kvs 35.9 19.5 19.5)
  set_tests_properties(formats.StoreSpecPythonExampleVersion3 PROPERTIES
                       PASS_REGULAR_EXPRESSION "k1, k2 +0\\.212708, 0\\.0608459")
  # The example in formats/STORE.md is the script, character for character.
  add_test(NAME formats.StoreSpecPythonExampleIsTheSpecs
           COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/formats/spec_example_matches.py
                   ${PROJECT_SOURCE_DIR}/formats/STORE.md
                   ${CMAKE_CURRENT_SOURCE_DIR}/formats/store_example.py)
  # The NIfTI reader against nibabel on nibabel's sample files (Debian python3-nibabel).
  add_test(NAME formats.NiftiMatchesNibabel
           COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/formats/nifti_matches_nibabel.py
                   $<TARGET_FILE:kinvis> ${CMAKE_CURRENT_BINARY_DIR}/nifti-nibabel)
  set_tests_properties(formats.NiftiMatchesNibabel PROPERTIES TIMEOUT 300)
  # TIFF stacks written by tifffile and tiffcp (Debian python3-tifffile, libtiff-tools).
  add_test(NAME formats.TiffMatchesTifffile
           COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/formats/tiff_matches_tifffile.py
                   $<TARGET_FILE:kinvis> ${CMAKE_CURRENT_BINARY_DIR}/tiff-tifffile)
  set_tests_properties(formats.TiffMatchesTifffile PROPERTIES TIMEOUT 300)
endif()

# The folders' layering (runtime/README.md), checked on every include.
if(EXISTS /usr/bin/python3)
  add_test(NAME layering.IncludesKeepToTheDataFlow
           COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/layering_test.py
                   ${PROJECT_SOURCE_DIR} --self-test)
endif()

# The formatting the repository declares (.clang-format), checked on every tracked source, and
# a badly formatted file that the same check must reject.
find_program(CLANG_FORMAT_PROGRAM clang-format)
if(CLANG_FORMAT_PROGRAM)
  add_test(NAME format.SourcesFollowClangFormat
           COMMAND ${PROJECT_SOURCE_DIR}/scripts/check-format.sh)
  configure_file(${CMAKE_CURRENT_SOURCE_DIR}/data/format/badly_formatted.cpp.txt
                 ${CMAKE_CURRENT_BINARY_DIR}/format-check/badly_formatted.cpp COPYONLY)
  add_test(NAME format.ABadlyFormattedFileFails
           COMMAND ${PROJECT_SOURCE_DIR}/scripts/check-format.sh
                   ${CMAKE_CURRENT_BINARY_DIR}/format-check/badly_formatted.cpp)
  set_tests_properties(format.ABadlyFormattedFileFails PROPERTIES
                       PASS_REGULAR_EXPRESSION "badly_formatted.cpp is not formatted")
else()
  # scripts/packages.txt installs it; a machine without it fails here rather than skip the check.
  add_test(NAME format.SourcesFollowClangFormat
           COMMAND ${PROJECT_SOURCE_DIR}/scripts/check-format.sh)
endif()
