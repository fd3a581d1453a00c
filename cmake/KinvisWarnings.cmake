# kinvis_warnings: the warning set every kinvis target links (STYLE.md practice 8).
add_library(kinvis_warnings INTERFACE)
target_compile_options(kinvis_warnings INTERFACE
  $<$<COMPILE_LANGUAGE:CXX>:-Wall -Wextra -Wpedantic -Wshadow -Wnon-virtual-dtor
    -Wold-style-cast -Wcast-align -Wunused -Woverloaded-virtual -Wnull-dereference
    -Wimplicit-fallthrough -Wno-missing-field-initializers>)
if(KINVIS_STRICT)
  target_compile_options(kinvis_warnings INTERFACE -Werror)
endif()

# kinvis_options: language level and sanitizers for kinvis's own targets.
add_library(kinvis_options INTERFACE)
target_compile_features(kinvis_options INTERFACE cxx_std_20)
# No fused multiply-adds behind our back: stores must be bit-identical on every x86-64 CPU.
target_compile_options(kinvis_options INTERFACE -ffp-contract=off)
target_compile_definitions(kinvis_options INTERFACE KINVIS_VERSION_STRING="${PROJECT_VERSION}")
if(KINVIS_SANITIZE)
  string(REPLACE ";" "," _kinvis_sanitizers "${KINVIS_SANITIZE}")
  target_compile_options(kinvis_options INTERFACE -fsanitize=${_kinvis_sanitizers}
                         -fno-omit-frame-pointer -fno-sanitize-recover=all)
  target_link_options(kinvis_options INTERFACE -fsanitize=${_kinvis_sanitizers})
endif()
# libFuzzer's coverage in every kinvis library; the fuzz executables add -fsanitize=fuzzer.
# Clang lowers __fp16 conversions (formats/brick_codec.cpp) to compiler-rt's builtins, which
# GCC's runtime library lacks.
if(KINVIS_FUZZ)
  target_compile_options(kinvis_options INTERFACE -fsanitize=fuzzer-no-link)
  execute_process(COMMAND ${CMAKE_CXX_COMPILER} --rtlib=compiler-rt -print-libgcc-file-name
                  OUTPUT_VARIABLE _kinvis_builtins OUTPUT_STRIP_TRAILING_WHITESPACE)
  target_link_libraries(kinvis_options INTERFACE ${_kinvis_builtins})
endif()

# Adds a kinvis library with the project's options and warnings.
function(kinvis_library name)
  cmake_parse_arguments(ARG "" "" "SOURCES;PUBLIC;PRIVATE" ${ARGN})
  add_library(${name} STATIC ${ARG_SOURCES})
  target_include_directories(${name} PUBLIC ${PROJECT_SOURCE_DIR})
  target_link_libraries(${name} PUBLIC kinvis_options ${ARG_PUBLIC}
                        PRIVATE kinvis_warnings ${ARG_PRIVATE})
endfunction()

# Embeds text files into a generated source added to `target` (cmake/embed_files.cmake).
function(kinvis_embed_files target)
  cmake_parse_arguments(ARG "" "OUTPUT;HEADER;LOOKUP;NAMES" "FILES" ${ARGN})
  string(REPLACE ";" "|" file_list "${ARG_FILES}")
  add_custom_command(
    OUTPUT ${ARG_OUTPUT}
    COMMAND ${CMAKE_COMMAND} -DOUTPUT=${ARG_OUTPUT} -DFILES=${file_list} -DHEADER=${ARG_HEADER}
            -DLOOKUP=${ARG_LOOKUP} -DNAMES=${ARG_NAMES}
            -P ${PROJECT_SOURCE_DIR}/cmake/embed_files.cmake
    DEPENDS ${ARG_FILES} ${PROJECT_SOURCE_DIR}/cmake/embed_files.cmake
    COMMENT "Embedding ${ARG_HEADER} files"
    VERBATIM)
  target_sources(${target} PRIVATE ${ARG_OUTPUT})
endfunction()
