# The one executable. CLI11 is confined to main.cpp; each subcommand has its own file.
add_executable(kinvis main.cpp preprocess_command.cpp info_command.cpp generate_command.cpp
                      render_command.cpp bench_command.cpp view_command.cpp mpi_ranks.cpp)
target_link_libraries(kinvis PRIVATE kinvis_preprocess kinvis_view kinvis_gl kinvis_render kinvis_formats kinvis_base
                      CLI11::CLI11 nlohmann_json::nlohmann_json kinvis_warnings)
# MPI is confined to mpi_ranks.cpp.
if(MPI_C_FOUND)
  target_link_libraries(kinvis PRIVATE MPI::MPI_C)
  set_source_files_properties(mpi_ranks.cpp PROPERTIES COMPILE_DEFINITIONS KINVIS_HAVE_MPI=1)
endif()
