// bpc/sampler/rng.hpp - the portable seeded generator shared bit-for-bit with tools/bpc_ref/rng.py.
//
// SplitMix64 produces 64-bit words; a uniform in (0, 1) is ((x >> 11) + 0.5) / 2^53; normals come from
// Box-Muller in float64 (r = sqrt(-2 ln u1); cos(2 pi u2) first, then sin(2 pi u2)) and are rounded to
// float32 at the end. Every call to normal() starts a fresh Box-Muller pair: when it asks for an odd count
// the last sine is discarded, exactly as the Python does, so a sequence of calls with the same counts gives
// the same numbers on both sides. The float64 arithmetic is written in the same order as the Python;
// with the same libm (glibc on x86-64) the float32 outputs are identical.
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "bpc/core/tensor.hpp"

namespace bpc {

/// Portable SplitMix64 + Box-Muller normal generator (see the file comment). Cheap to copy; a copy
/// continues the same stream independently.
class Rng {
 public:
  /// Seeds the generator: the state is the seed itself (as in rng.py).
  explicit Rng(std::uint64_t seed = 0) : state_(seed) {}

  /// The current 64-bit state (for saving / restoring a stream).
  std::uint64_t state() const { return state_; }
  /// Replaces the state.
  void set_state(std::uint64_t s) { state_ = s; }

  /// Next SplitMix64 word.
  std::uint64_t next_u64() {
    state_ += 0x9E3779B97F4A7C15ULL;
    std::uint64_t z = state_;
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
    return z ^ (z >> 31);
  }

  /// Uniform double in the open interval (0, 1): ((x >> 11) + 0.5) / 2^53.
  double uniform() { return (static_cast<double>(next_u64() >> 11) + 0.5) / 9007199254740992.0; }

  /// Writes n standard normals (float32) to out; one Box-Muller pair per two values, the trailing sine
  /// of an odd n is dropped (rng.py's Rng.normal(n)).
  void normal(float* out, std::size_t n) {
    const double two_pi = 2 * 3.141592653589793;  // Python: 2 * math.pi (evaluated first)
    for (std::size_t i = 0; i < n; i += 2) {
      const double u1 = uniform();
      const double u2 = uniform();
      const double r = std::sqrt(-2.0 * std::log(u1));
      out[i] = static_cast<float>(r * std::cos(two_pi * u2));
      if (i + 1 < n) out[i + 1] = static_cast<float>(r * std::sin(two_pi * u2));
    }
  }

  /// n standard normals as a vector (one normal(n) call).
  std::vector<float> normal(std::size_t n) {
    std::vector<float> v(n);
    normal(v.data(), n);
    return v;
  }

  /// A [rows, cols] row-major matrix filled by one normal(rows * cols) call: the same numbers as
  /// `rng.normal(rows * cols).reshape(rows, cols)` in Python.
  Mat normal_mat(Eigen::Index rows, Eigen::Index cols) {
    Mat m(rows, cols);
    normal(m.data(), static_cast<std::size_t>(rows * cols));
    return m;
  }

 private:
  std::uint64_t state_;
};

}  // namespace bpc
