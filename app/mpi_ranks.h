// The MPI side of `mpirun -n N kinvis preprocess` (issue 17): the only place that includes
// MPI's headers. Built without MPI, startRanks() finds none and preprocessing runs as one
// process (and refuses to be started as several).
#pragma once

#include <cstdlib>
#include <memory>
#include <string>

#include "preprocess/ranks.h"

namespace kinvis::app {

// The processes an MPI launcher (Open MPI's mpirun, MPICH's Hydra) or Slurm's srun started
// this one among, from the environment they set (srun's step, not a batch job's allocation);
// 1 when none did.
long launchedProcesses();

class ProcessRanks : public Ranks {
 public:
  // Ends the whole job, every rank, with `code` (after this rank has said why).
  [[noreturn]] void abort(int code) {
    abortJob(code);
    std::_Exit(code);
  }

 protected:
  virtual void abortJob(int code) = 0;
};

// Started as one of several processes by an MPI launcher: MPI initialised (and finalised when
// the result is destroyed); otherwise, or in a build without MPI, null.
std::unique_ptr<ProcessRanks> startRanks();

}  // namespace kinvis::app
