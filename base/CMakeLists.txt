kinvis_library(kinvis_base
  SOURCES error.cpp check.cpp interrupt.cpp progress.cpp
  PRIVATE nlohmann_json::nlohmann_json)
