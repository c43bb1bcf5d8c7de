// bpc/nn/linear.hpp - fully connected layer y = x W^T + b.
#pragma once

#include "bpc/core/tensor.hpp"
#include "bpc/core/weights.hpp"

namespace bpc::nn {

/// PyTorch nn.Linear. Parameters `weight [out, in]`, optional `bias [out]`; the weight is transposed once at
/// load time (WeightMap::take_linear) to kernel layout [in, out], so forward is one plain GEMM.
class Linear {
 public:
  Linear() = default;
  /// Loads `weight` (and `bias` when `bias`) from `w`, a view scoped to this module (e.g. w.scope("linear1.")).
  Linear(WeightMap w, std::int64_t in_features, std::int64_t out_features, bool bias = true)
      : w_(w.take_linear("weight", out_features, in_features)) {
    if (bias) b_ = w.take_vec("bias", out_features).transpose();
  }

  /// y = x W^T + b for x [T, in]; y is resized to [T, out] and must not alias x.
  void forward(const MatRef& x, Mat& y) const {
    BPC_CHECK(x.cols() == w_.rows(), "Linear: input has ", x.cols(), " columns, expected ", w_.rows());
    y.resize(x.rows(), w_.cols());
    y.noalias() = x * w_;
    if (b_.size()) y.rowwise() += b_;
  }

  /// y = cat(a, b, dim=-1) W^T + bias without forming the concatenation: a [T, na], b [T, in - na].
  void forward_concat(const MatRef& a, const MatRef& b, Mat& y) const {
    BPC_CHECK(a.rows() == b.rows() && a.cols() + b.cols() == w_.rows(), "Linear: concatenated input [", a.rows(),
              ", ", a.cols(), "] + [", b.rows(), ", ", b.cols(), "] does not match in_features ", w_.rows());
    y.resize(a.rows(), w_.cols());
    y.noalias() = a * w_.topRows(a.cols());
    y.noalias() += b * w_.bottomRows(b.cols());
    if (b_.size()) y.rowwise() += b_;
  }

  std::int64_t in_features() const { return w_.rows(); }
  std::int64_t out_features() const { return w_.cols(); }
  bool has_bias() const { return b_.size() != 0; }
  /// Weight in kernel layout [in, out].
  const Mat& weight_t() const { return w_; }
  /// Bias [1, out] (empty without bias).
  const RowVec& bias() const { return b_; }

 private:
  Mat w_;     // [in, out]
  RowVec b_;  // [out] or empty
};

}  // namespace bpc::nn
