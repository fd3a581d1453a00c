#include "app/mpi_ranks.h"

#include <algorithm>
#include <cstdint>
#include <cstdlib>
#include <vector>

#include "base/error.h"

#ifdef KINVIS_HAVE_MPI
// MPI's C interface only (Open MPI's mpi.h would otherwise pull in its C++ bindings).
#define OMPI_SKIP_MPICXX 1
#define MPICH_SKIP_MPICXX 1
#include <mpi.h>
#endif

#if defined(__SANITIZE_ADDRESS__)
#include <sanitizer/lsan_interface.h>
#define KINVIS_LSAN 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
#include <sanitizer/lsan_interface.h>
#define KINVIS_LSAN 1
#endif
#endif

namespace kinvis::app {

long launchedProcesses() {
  for (const char* name : {"OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "SLURM_STEP_NUM_TASKS"})
    if (const char* value = std::getenv(name)) return std::max(1L, std::atol(value));
  return 1;
}

#ifdef KINVIS_HAVE_MPI

namespace {

// Open MPI 4.1 never frees much of what MPI_Init allocates, some of it in components it unloads
// at MPI_Finalize, so that LeakSanitizer (scripts/sanitize.sh) reports them as leaks of an
// "<unknown module>" that no suppression can name. What MPI's calls allocate on this thread is
// not kinvis's to free: it is left out of the leak check, and everything else stays in it. (Its
// own threads' blocks, unreachable only once MPI_Finalize has unloaded their modules, are why the
// check is made just before MPI_Finalize instead of at exit: see ~MpiRanks.)
class MpiCall {
 public:
#ifdef KINVIS_LSAN
  MpiCall() {
    __lsan_disable();
  }
  ~MpiCall() {
    __lsan_enable();
  }
#else
  MpiCall() {}  // NOLINT(modernize-use-equals-default): a const one needs a user-provided one
#endif
  MpiCall(const MpiCall&) = delete;
  MpiCall& operator=(const MpiCall&) = delete;
};

class MpiRanks final : public ProcessRanks {
 public:
  MpiRanks() {
    // The pipeline's TBB workers never call MPI; only the main thread does.
    const MpiCall call;
    int provided = 0;
    MPI_Init_thread(nullptr, nullptr, MPI_THREAD_FUNNELED, &provided);
    MPI_Comm_rank(MPI_COMM_WORLD, &rank_);
    MPI_Comm_size(MPI_COMM_WORLD, &size_);
  }
  ~MpiRanks() override {
#ifdef KINVIS_LSAN
    // Everything kinvis did is done: the leak check now, while MPI's own blocks are reachable
    // (the usual one at exit is then skipped).
    __lsan_do_leak_check();
#endif
    const MpiCall call;
    MPI_Finalize();
  }
  int rank() const override {
    return rank_;
  }
  int size() const override {
    return size_;
  }
  void barrier() override {
    const MpiCall call;
    MPI_Barrier(MPI_COMM_WORLD);
  }
  std::vector<std::uint64_t> allGather(std::span<const std::uint64_t> words) override {
    std::vector<std::uint64_t> all(words.size() * static_cast<std::size_t>(size_));
    const MpiCall call;
    MPI_Allgather(words.data(), static_cast<int>(words.size()), MPI_UINT64_T, all.data(),
                  static_cast<int>(words.size()), MPI_UINT64_T, MPI_COMM_WORLD);
    return all;
  }

 protected:
  void abortJob(int code) override {
    MPI_Abort(MPI_COMM_WORLD, code);
  }

 private:
  int rank_ = 0, size_ = 1;
};

}  // namespace

std::unique_ptr<ProcessRanks> startRanks() {
  // MPI_Init costs a third of a second even alone, so only where a launcher started several.
  const long launched = launchedProcesses();
  if (launched <= 1) return nullptr;
  auto ranks = std::make_unique<MpiRanks>();
  // Another MPI's launcher (kinvis is built with Open MPI) starts processes that each find
  // themselves alone, and every one would write the whole store.
  if (ranks->size() != launched)
    throw UsageError("preprocess was started as " + std::to_string(launched) +
                         " processes (mpirun or srun), but MPI finds " +
                         std::to_string(ranks->size()) +
                         " (a launcher of another MPI than the Open MPI kinvis is built with?)",
                     "start it with this MPI's mpirun, or as one process");
  return ranks;
}

#else

std::unique_ptr<ProcessRanks> startRanks() {
  return nullptr;
}

#endif

}  // namespace kinvis::app
