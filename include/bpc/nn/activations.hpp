// bpc/nn/activations.hpp - element-wise activations and the row-wise softmax (all in place, vectorised
// through Eigen's packet math).
#pragma once

#include <Eigen/Core>
#include <unsupported/Eigen/SpecialFunctions>

#include <cmath>
#include <limits>

#include "bpc/core/tensor.hpp"

namespace bpc::nn {

/// Exact GELU, x * Phi(x) = 0.5 x (1 + erf(x / sqrt 2)) (PyTorch's default, not the tanh form), in place on
/// x[0..n). The one definition: gelu_ and the GEMM's GELU epilogue (nn/gemm.hpp) both call it.
inline void gelu_span_(float* x, Eigen::Index n) {
  auto a = Eigen::Map<Eigen::ArrayXf>(x, n);
  a = 0.5f * a * (1.0f + (a * static_cast<float>(M_SQRT1_2)).erf());
}

/// gelu_span_ over every element of x.
inline void gelu_(Mat& x) { gelu_span_(x.data(), x.size()); }

/// SiLU (swish), x * sigmoid(x) = x / (1 + exp(-x)). In place.
inline void silu_(Mat& x) {
  auto a = x.array();
  a = a / (1.0f + (-a).exp());
}

/// ELU with alpha = 1: x for x > 0, exp(x) - 1 otherwise. In place. Written as
/// max(x, 0) + (exp(min(x, 0)) - 1) so it vectorises (Eigen's select does not); exact for x > 0, absolute
/// error below ~1e-7 near 0 (vs expm1).
inline void elu_(Mat& x) {
  auto a = x.array();
  a = a.max(0.0f) + (a.min(0.0f).exp() - 1.0f);
}

/// Row-wise numerically stable softmax of `scale * x`, in place. `mask` (nullable, one entry per column,
/// nonzero = excluded) gives excluded columns probability exactly 0; at least one column must be kept.
inline void softmax_rows_(Eigen::Ref<Mat> x, float scale = 1.0f, const Mask* mask = nullptr) {
  const Eigen::Index n = x.cols();
  if (mask) {
    BPC_CHECK(static_cast<Eigen::Index>(mask->size()) == n, "softmax: mask has ", mask->size(), " entries for ", n,
              " columns");
    bool any = false;
    for (auto m : *mask) any |= (m == 0);
    BPC_CHECK(any, "softmax: every key is masked (a fully padded sequence has no attention output)");
  }
  const float ninf = -std::numeric_limits<float>::infinity();
  for (Eigen::Index r = 0; r < x.rows(); ++r) {
    auto row = x.row(r).array();
    if (mask)
      for (Eigen::Index j = 0; j < n; ++j)
        if ((*mask)[j]) row(j) = ninf;
    const float m = row.maxCoeff();
    row = ((row - m) * scale).exp();
    if (mask)
      for (Eigen::Index j = 0; j < n; ++j)
        if ((*mask)[j]) row(j) = 0.0f;
    row *= 1.0f / row.sum();
  }
}

}  // namespace bpc::nn
