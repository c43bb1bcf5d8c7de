// bpc/nn/layer_norm.hpp - LayerNorm over the last dimension (the row).
#pragma once

#include "bpc/core/tensor.hpp"
#include "bpc/core/weights.hpp"

namespace bpc::nn {

/// PyTorch nn.LayerNorm(d) over each row: (x - mean) / sqrt(var + eps) * weight + bias, biased variance,
/// eps 1e-5. Parameters `weight [d]`, `bias [d]`.
class LayerNorm {
 public:
  LayerNorm() = default;
  /// Loads `weight` and `bias` from `w` (scoped to this module).
  LayerNorm(WeightMap w, std::int64_t d, float eps = 1e-5f)
      : g_(w.take_vec("weight", d).transpose()), b_(w.take_vec("bias", d).transpose()), eps_(eps) {}
  /// From explicit parameters (tests, fused code).
  LayerNorm(RowVec weight, RowVec bias, float eps = 1e-5f) : g_(std::move(weight)), b_(std::move(bias)), eps_(eps) {}

  /// Normalises every row of x [T, d] in place.
  void forward_(Mat& x) const { forward_rows_(x, 0, x.rows()); }

  /// Normalises rows [r0, r0 + n) of x in place (the row-parallel transformer's per-thread blocks).
  void forward_rows_(Mat& x, Eigen::Index r0, Eigen::Index n) const {
    BPC_CHECK(x.cols() == g_.size(), "LayerNorm: input has ", x.cols(), " columns, expected ", g_.size());
    const float inv_d = 1.0f / static_cast<float>(x.cols());
    for (Eigen::Index r = r0; r < r0 + n; ++r) {
      auto row = x.row(r).array();
      const float mean = row.sum() * inv_d;
      row -= mean;
      const float var = row.square().sum() * inv_d;
      row = row * (1.0f / std::sqrt(var + eps_)) * g_.array() + b_.array();
    }
  }

  std::int64_t dim() const { return g_.size(); }

 private:
  RowVec g_, b_;
  float eps_ = 1e-5f;
};

}  // namespace bpc::nn
