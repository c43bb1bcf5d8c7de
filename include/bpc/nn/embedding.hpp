// bpc/nn/embedding.hpp - time-step sinusoid, LCM guidance-scale embedding, learned positional table.
#pragma once

#include <cmath>

#include "bpc/core/tensor.hpp"
#include "bpc/core/weights.hpp"

namespace bpc::nn {

/// bpc_ref.nn.timestep_sinusoid for one time step (diffusers get_timestep_embedding): [1, dim].
/// freq_i = exp(-ln(max_period) i / (half - shift)), i < half = dim / 2; emb = [sin(t f), cos(t f)],
/// [cos, sin] when `flip_sin_to_cos`; a zero column is appended for odd dim. Computed in double (the
/// arguments reach ~1000 rad, where float32 would lose ~1e-4), then rounded to float.
inline RowVec timestep_sinusoid(double t, std::int64_t dim, bool flip_sin_to_cos = true,
                                double downscale_freq_shift = 0.0, double max_period = 10000.0) {
  const std::int64_t half = dim / 2;
  RowVec e = RowVec::Zero(dim);
  for (std::int64_t i = 0; i < half; ++i) {
    const double f = std::exp(-std::log(max_period) * static_cast<double>(i) / (half - downscale_freq_shift));
    const double s = std::sin(t * f), c = std::cos(t * f);
    e(i) = static_cast<float>(flip_sin_to_cos ? c : s);
    e(half + i) = static_cast<float>(flip_sin_to_cos ? s : c);
  }
  return e;
}

/// bpc_ref.nn.guidance_scale_embedding (MotionLCM): w' = 1000 w, f_i = exp(-ln(1e4) i / (half - 1)),
/// emb = [sin(w' f), cos(w' f)] ([1, dim], zero column appended for odd dim). Computed in double.
inline RowVec guidance_scale_embedding(double w, std::int64_t dim = 256) {
  const std::int64_t half = dim / 2;
  BPC_CHECK(half >= 2, "guidance_scale_embedding: dim ", dim, " is too small (need >= 4)");
  const double ws = w * 1000.0, scale = std::log(10000.0) / static_cast<double>(half - 1);
  RowVec e = RowVec::Zero(dim);
  for (std::int64_t i = 0; i < half; ++i) {
    const double a = ws * std::exp(-scale * static_cast<double>(i));
    e(i) = static_cast<float>(std::sin(a));
    e(half + i) = static_cast<float>(std::cos(a));
  }
  return e;
}

/// A learned positional table [n, d] (a PyTorch Parameter; [n, 1, d] as MLD stores it is accepted too).
class PositionalTable {
 public:
  PositionalTable() = default;
  /// Takes tensor `name` from `w`, shape [n, d] or [n, 1, d]; n = -1 accepts any length.
  PositionalTable(WeightMap w, const std::string& name, std::int64_t n, std::int64_t d) {
    const Shape s = w.shape(name);
    Tensor t = s.size() == 3 ? w.take(name, {n, 1, d}) : w.take(name, {n, d});
    table_ = ConstMatMap(t.data.data(), t.shape[0], d);
    name_ = w.prefix() + name;
  }
  /// From an explicit table (tests).
  explicit PositionalTable(Mat table, std::string name = "positional table") : table_(std::move(table)), name_(std::move(name)) {}

  /// x.row(i) += table.row(offset + i) for every row of x [T, d]; errors if offset + T > n.
  void add_(Mat& x, std::int64_t offset = 0) const {
    BPC_CHECK(x.cols() == table_.cols(), name_, ": input has ", x.cols(), " columns, table is ", table_.cols(), " wide");
    BPC_CHECK(offset >= 0 && offset + x.rows() <= table_.rows(), name_, ": sequence of ", x.rows(),
              " rows at offset ", offset, " exceeds the table's ", table_.rows(), " positions");
    x += table_.middleRows(offset, x.rows());
  }

  std::int64_t max_len() const { return table_.rows(); }
  const Mat& table() const { return table_; }

 private:
  Mat table_;
  std::string name_;
};

}  // namespace bpc::nn
