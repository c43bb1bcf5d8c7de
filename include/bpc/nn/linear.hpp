// bpc/nn/linear.hpp - fully connected layer y = x W^T + b.
#pragma once

#include "bpc/core/tensor.hpp"
#include "bpc/core/weights.hpp"
#include "bpc/nn/gemm.hpp"

namespace bpc::nn {

/// PyTorch nn.Linear. Parameters `weight [out, in]`, optional `bias [out]`; the weight is transposed once at
/// load time (WeightMap::take_linear) to kernel layout [in, out] and packed into the GEMM's panels
/// (nn/gemm.hpp), so forward is one gemm_packed with the bias (and an optional epilogue) fused.
class Linear {
 public:
  Linear() = default;
  /// Loads `weight` (and `bias` when `bias`) from `w`, a view scoped to this module (e.g. w.scope("linear1.")).
  Linear(WeightMap w, std::int64_t in_features, std::int64_t out_features, bool bias = true)
      : w_(w.take_linear("weight", out_features, in_features)) {
    if (bias) b_ = w.take_vec("bias", out_features).transpose();
  }

  /// y = x W^T + b for x [T, in]; y is resized to [T, out] and must not alias x.
  void forward(const MatRef& x, Mat& y, Epilogue ep = Epilogue::kStore) const {
    y.resize(x.rows(), w_.cols());
    forward_into(x, y, ep);
  }
  /// forward into an existing y [T, out] (a block of a larger matrix, e.g. some rows of x's owner), with
  /// `ep` applied (Epilogue::kAdd: y += x W^T + b, the residual connection).
  void forward_into(const MatRef& x, Eigen::Ref<Mat> y, Epilogue ep = Epilogue::kStore) const {
    BPC_CHECK(x.cols() == w_.rows(), "Linear: input has ", x.cols(), " columns, expected ", w_.rows());
    BPC_CHECK(y.rows() == x.rows() && y.cols() == w_.cols(), "Linear: output is [", y.rows(), ", ", y.cols(),
              "], expected [", x.rows(), ", ", w_.cols(), "]");
    gemm_packed(rows_of(x), x.rows(), w_.view(), bias_ptr(), y.data(), y.outerStride(), ep);
  }

  /// y = cat(a, b, dim=-1) W^T + bias without forming the concatenation: a [T, na], b [T, in - na].
  void forward_concat(const MatRef& a, const MatRef& b, Mat& y) const {
    y.resize(a.rows(), w_.cols());
    forward_concat_into(a, b, y);
  }
  /// forward_concat into an existing y [T, out] (e.g. a block of rows of a larger matrix).
  void forward_concat_into(const MatRef& a, const MatRef& b, Eigen::Ref<Mat> y) const {
    BPC_CHECK(a.rows() == b.rows() && a.cols() + b.cols() == w_.rows(), "Linear: concatenated input [", a.rows(),
              ", ", a.cols(), "] + [", b.rows(), ", ", b.cols(), "] does not match in_features ", w_.rows());
    BPC_CHECK(y.rows() == a.rows() && y.cols() == w_.cols(), "Linear: output is [", y.rows(), ", ", y.cols(),
              "], expected [", a.rows(), ", ", w_.cols(), "]");
    gemm_packed_concat(rows_of(a), rows_of(b), a.rows(), w_.view(), bias_ptr(), y.data(), y.outerStride());
  }

  std::int64_t in_features() const { return w_.rows(); }
  std::int64_t out_features() const { return w_.cols(); }
  bool has_bias() const { return b_.size() != 0; }

 private:
  PackedWeight w_;  // [in, out], packed
  RowVec b_;        // [out] or empty

  const float* bias_ptr() const { return b_.size() ? b_.data() : nullptr; }
};

}  // namespace bpc::nn
