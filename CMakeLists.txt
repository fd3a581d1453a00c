cmake_minimum_required(VERSION 3.25)
project(kinvis VERSION 0.1.0 LANGUAGES C CXX
        DESCRIPTION "Kinetic visualization of 3D shape at any data size")

option(KINVIS_STRICT "Treat warnings as errors (CI turns this on)" OFF)
option(KINVIS_BUILD_TESTS "Build the GoogleTest suite" ON)
option(KINVIS_BUILD_BENCHMARKS "Build the benchmark harness" ON)
set(KINVIS_SANITIZE "" CACHE STRING "Sanitizers to build with: address;undefined or thread")
option(KINVIS_FUZZ "Build the libFuzzer targets (tests/fuzz; clang, the fuzz preset)" OFF)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_C_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
  set(CMAKE_CXX_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
endif()

list(APPEND CMAKE_MODULE_PATH "${CMAKE_CURRENT_SOURCE_DIR}/cmake"
     "/usr/lib/x86_64-linux-gnu/cmake/OpenVDB" "/usr/lib/cmake/OpenVDB")
include(KinvisWarnings)

find_package(Threads REQUIRED)
find_package(TBB CONFIG REQUIRED)
find_package(HDF5 REQUIRED COMPONENTS C)
find_package(ZLIB REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(BLOSC REQUIRED IMPORTED_TARGET blosc)
find_package(CLI11 CONFIG REQUIRED)
find_package(nlohmann_json CONFIG REQUIRED)
find_package(OpenVDB REQUIRED COMPONENTS openvdb)
find_package(assimp CONFIG REQUIRED)
find_package(PNG REQUIRED)
find_package(TIFF REQUIRED)
# Open MPI (Debian's libopenmpi-dev), optional: `mpirun -n N kinvis preprocess` splits the
# work between processes (app/mpi_ranks.cpp); without it preprocessing runs as one process.
find_package(MPI COMPONENTS C)
# OpenGL through libepoxy; headless contexts through EGL (Mesa's surfaceless platform).
pkg_check_modules(EPOXY REQUIRED IMPORTED_TARGET epoxy)
pkg_check_modules(EGL REQUIRED IMPORTED_TARGET egl)
# The viewer's window (GLFW) and panel (Dear ImGui, with its GLFW and OpenGL 3 backends).
pkg_check_modules(GLFW REQUIRED IMPORTED_TARGET glfw3)
pkg_check_modules(IMGUI REQUIRED IMPORTED_TARGET imgui)

# Where CTest finds CGAL's sample data (Debian libcgal-demo); extracted once at configure time.
set(KINVIS_CGAL_DATA_ARCHIVE "/usr/share/doc/libcgal-dev/data.tar.gz")
set(KINVIS_TEST_DATA_DIR "${CMAKE_BINARY_DIR}/test-data")

add_subdirectory(base)
add_subdirectory(formats)
add_subdirectory(preprocess)
add_subdirectory(runtime)
add_subdirectory(app)
if(KINVIS_FUZZ)
  add_subdirectory(tests/fuzz)
elseif(KINVIS_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(KINVIS_BUILD_BENCHMARKS)
  add_subdirectory(benchmarks)
endif()
