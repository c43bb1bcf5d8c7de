// tests/golden.hpp - helpers to read golden files written by tools/bpc_ref/golden.py and compare with them.
#pragma once

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "bpc/core/npz.hpp"
#include "bpc/core/tensor.hpp"
#include "bpc/core/weights.hpp"

namespace bpc::test {

/// Absolute path of a file under data/ (BPC_DATA_DIR is set by tests/CMakeLists.txt).
inline std::string data_path(const std::string& rel) { return std::string(BPC_DATA_DIR) + "/" + rel; }

/// The message of the bpc::Error that f throws, "" when it throws none.
template <class F>
std::string error_message(F&& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

/// One golden case: data/golden/<name>.npz with w.* weights, in.* inputs and out.* float64 references.
struct Golden {
  NpzFile z;
  explicit Golden(const std::string& name) : z(NpzFile::load(data_path("golden/" + name + ".npz"))) {}

  /// The module's weights (names without "w."); call finish() on it after loading to catch unused ones.
  WeightMap weights() const { return WeightMap(z.with_prefix("w.")); }
  /// Input "in.<name>" as a 2-d float matrix (1-d -> one row).
  Mat in(const std::string& name) const { return z.at("in." + name).tensor().mat(); }
  /// True when input "in.<name>" exists.
  bool has_in(const std::string& name) const { return z.has("in." + name); }
  /// Integer input "in.<name>" as a mask (nonzero = padded).
  Mask mask(const std::string& name) const {
    Mask m;
    for (auto v : z.at("in." + name).values<std::int64_t>()) m.push_back(v != 0);
    return m;
  }
  /// Reference "out.<name>".
  const NpyArray& out(const std::string& name) const { return z.at("out." + name); }
};

/// Largest scaled error max_i |got_i - ref_i| / (1 + |ref_i|) (ref in float64).
inline double scaled_error(const float* got, const std::vector<double>& ref) {
  double e = 0;
  for (size_t i = 0; i < ref.size(); ++i) e = std::max(e, std::abs(double(got[i]) - ref[i]) / (1.0 + std::abs(ref[i])));
  return e;
}

/// Expects `got` to match reference "out.<name>" of `g` element-wise within
/// |got - ref| <= tol * (1 + |ref|); shapes must agree (1-d refs compare with a [1, n] or [n, 1] Mat).
/// Prints the measured error so the test log shows the margin.
inline void expect_close(const Mat& got, const Golden& g, const std::string& name, double tol) {
  const NpyArray& ref = g.out(name);
  const std::int64_t rows = ref.shape.size() == 2 ? ref.shape[0] : 1;
  const std::int64_t cols = ref.shape.empty() ? 1 : ref.shape.back();
  ASSERT_EQ(got.size(), ref.numel()) << name << ": reference shape " << shape_str(ref.shape);
  if (ref.shape.size() == 2) {
    ASSERT_EQ(got.rows(), rows) << name;
    ASSERT_EQ(got.cols(), cols) << name;
  }
  const double e = scaled_error(got.data(), ref.values<double>());
  std::printf("[ golden ] %-28s max |err|/(1+|ref|) = %.3g (tol %.3g)\n", name.c_str(), e, tol);
  EXPECT_LE(e, tol) << name;
}

/// Like expect_close for angles in cycles (phase shifts S): the difference is taken modulo 1, since atan2
/// near +-0.5 may land on either side. Error is absolute (|d| <= tol), sizes must agree.
inline void expect_close_cyclic(const Mat& got, const Golden& g, const std::string& name, double tol) {
  const auto ref = g.out(name).values<double>();
  ASSERT_EQ(static_cast<size_t>(got.size()), ref.size()) << name;
  double e = 0;
  for (size_t i = 0; i < ref.size(); ++i) {
    double d = double(got.data()[i]) - ref[i];
    d -= std::round(d);
    e = std::max(e, std::abs(d));
  }
  std::printf("[ golden ] %-28s max |err| mod 1 = %.3g (tol %.3g)\n", name.c_str(), e, tol);
  EXPECT_LE(e, tol) << name;
}

}  // namespace bpc::test
