// bpc/core/error.hpp - the one exception type of the library and the checking helpers.
#pragma once

#include <sstream>
#include <stdexcept>
#include <string>
#include <utility>

namespace bpc {

/// The exception thrown by every bpc function on bad input, bad files or broken invariants.
/// The message always says what was being done (file, entry, tensor or key) and what is wrong.
class Error : public std::runtime_error {
 public:
  /// Creates an error with the full, human-readable message.
  explicit Error(const std::string& message) : std::runtime_error(message) {}
};

namespace detail {
/// Concatenates any streamable values into one string (used to build error messages lazily).
template <class... Args>
std::string concat(const Args&... args) {
  std::ostringstream os;
  (os << ... << args);
  return os.str();
}
}  // namespace detail

/// Throws bpc::Error with the concatenation of `args` as message.
template <class... Args>
[[noreturn]] void fail(const Args&... args) {
  throw Error(detail::concat(args...));
}

}  // namespace bpc

/// BPC_CHECK(cond, parts...): throws bpc::Error(concat(parts...)) when `cond` is false.
/// The message parts are only evaluated on failure.
#define BPC_CHECK(cond, ...)          \
  do {                                \
    if (!(cond)) ::bpc::fail(__VA_ARGS__); \
  } while (0)
