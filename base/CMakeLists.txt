kinvis_library(kinvis_base
  SOURCES error.cpp check.cpp interrupt.cpp progress.cpp min_max.cpp atomic_file.cpp
          byte_size.cpp memory_usage.cpp value_histogram.cpp isolated_worker.cpp text_file.cpp
  PRIVATE nlohmann_json::nlohmann_json)
# minMaxOf runs over every voxel; -O3 and no trapping semantics let GCC turn its lanes into
# packed min/max instructions.
set_source_files_properties(min_max.cpp PROPERTIES COMPILE_OPTIONS
  "-O3;-fno-math-errno;-fno-trapping-math")
