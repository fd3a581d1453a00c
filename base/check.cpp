#include "base/check.h"

#include <cstdio>
#include <cstdlib>

namespace kinvis::detail {
void checkFailed(const char* file, int line, const char* condition, const std::string& values) {
  std::fprintf(stderr, "kinvis: internal check failed at %s:%d: %s%s%s\n", file, line, condition,
               values.empty() ? "" : " (", values.empty() ? "" : (values + ")").c_str());
  std::fflush(stderr);
  std::abort();
}
}  // namespace kinvis::detail
