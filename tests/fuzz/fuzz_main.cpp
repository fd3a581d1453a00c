// One libFuzzer executable per target: KINVIS_FUZZ_TARGET names it (tests/fuzz/CMakeLists.txt).
#include <cstdio>
#include <cstdlib>
#include <new>

#include "tests/fuzz/fuzz_targets.h"

namespace {
const kinvis::fuzz::Target& theTarget() {
  static const kinvis::fuzz::Target* target = kinvis::fuzz::findTarget(KINVIS_FUZZ_TARGET);
  if (target == nullptr) {
    std::fprintf(stderr, "no fuzz target called %s\n", KINVIS_FUZZ_TARGET);
    std::abort();
  }
  return *target;
}
}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  kinvis::fuzz::initialize();
  theTarget();
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  theTarget().run(data, size);
  return 0;
}

// ASan's operator new reports an allocation it cannot make as a fatal "out of memory" and never
// throws, where the C++ library throws std::bad_alloc for kinvis to turn into an error message
// (OpenVDB allocates what a damaged size field says: the vdb target). These replace it in the
// fuzz executables only, through malloc, which ASan still checks (allocator_may_return_null=1
// in scripts/fuzz.sh makes it return null instead of aborting).
void* operator new(std::size_t size) {
  if (void* p = std::malloc(size == 0 ? 1 : size)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t size) {
  return operator new(size);
}
void* operator new(std::size_t size, const std::nothrow_t&) noexcept {
  return std::malloc(size == 0 ? 1 : size);
}
void* operator new[](std::size_t size, const std::nothrow_t&) noexcept {
  return std::malloc(size == 0 ? 1 : size);
}
void operator delete(void* p) noexcept {
  std::free(p);
}
void operator delete[](void* p) noexcept {
  std::free(p);
}
void operator delete(void* p, std::size_t) noexcept {
  std::free(p);
}
void operator delete[](void* p, std::size_t) noexcept {
  std::free(p);
}

// The same options under libFuzzer, kinvis_fuzz_replay's ASan build or a bare run of a finding.
extern "C" const char* __asan_default_options() {
  return "allocator_may_return_null=1:detect_leaks=1";
}
