// The processes one preprocessing run is split across (issue 17: `mpirun -n N kinvis
// preprocess`). The pipeline sees only this interface; app/mpi_ranks.cpp implements it with
// MPI, so nothing else includes MPI's headers, and a build without MPI runs serially.
#pragma once

#include <cstdint>
#include <span>
#include <vector>

namespace kinvis {

class Ranks {
 public:
  virtual ~Ranks() = default;
  virtual int rank() const = 0;
  virtual int size() const = 0;
  // Returns once every rank has called it.
  virtual void barrier() = 0;
  // Every rank's `words`, in rank order; every rank passes the same number of words.
  virtual std::vector<std::uint64_t> allGather(std::span<const std::uint64_t> words) = 0;
};

}  // namespace kinvis
