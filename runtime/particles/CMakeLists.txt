# runtime/particles/: the particle systems and their rules, over a mesh or a store's bricks.
file(GLOB particles_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
kinvis_library(kinvis_particles
  SOURCES ${particles_sources}
  PUBLIC kinvis_surface kinvis_bricks kinvis_base TBB::tbb)
# The simulation step runs over every particle: -O3 and no errno/trapping let GCC vectorise
# the neighbour pass (packed square roots) and inline square roots elsewhere. None of these
# changes a floating-point result.
set_source_files_properties(neighbor_sums.cpp neighbor_grid.cpp mesh_particles.cpp
  particle_rules.cpp particle_slots.cpp volume_particles.cpp
  PROPERTIES COMPILE_OPTIONS "-O3;-fno-math-errno;-fno-trapping-math")
