// Invariant checks (STYLE.md practice 5). A failed check is a bug in kinvis, not bad input: it
// prints the condition, the values and the location, then aborts. KINVIS_DCHECK compiles away in
// release builds and is the only kind allowed in hot loops.
#pragma once

#include <sstream>
#include <string>

namespace kinvis::detail {
[[noreturn]] void checkFailed(const char* file, int line, const char* condition,
                              const std::string& values);

template <typename A, typename B>
std::string formatPair(const A& a, const B& b) {
  std::ostringstream out;
  out << a << " vs " << b;
  return out.str();
}
}  // namespace kinvis::detail

#define KINVIS_CHECK(condition)                                                          \
  do {                                                                                   \
    if (!(condition)) ::kinvis::detail::checkFailed(__FILE__, __LINE__, #condition, {}); \
  } while (0)

#define KINVIS_CHECK_OP(a, op, b)                                                    \
  do {                                                                               \
    const auto& kinvisA = (a);                                                       \
    const auto& kinvisB = (b);                                                       \
    if (!(kinvisA op kinvisB))                                                       \
      ::kinvis::detail::checkFailed(__FILE__, __LINE__, #a " " #op " " #b,           \
                                    ::kinvis::detail::formatPair(kinvisA, kinvisB)); \
  } while (0)

#define KINVIS_CHECK_EQ(a, b) KINVIS_CHECK_OP(a, ==, b)
#define KINVIS_CHECK_LE(a, b) KINVIS_CHECK_OP(a, <=, b)
#define KINVIS_CHECK_LT(a, b) KINVIS_CHECK_OP(a, <, b)

#ifdef NDEBUG
#define KINVIS_DCHECK(condition) \
  do {                           \
  } while (false && (condition))
#else
#define KINVIS_DCHECK(condition) KINVIS_CHECK(condition)
#endif
