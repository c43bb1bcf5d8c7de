// bpc/nn/conv1d.hpp - 1-D convolution over time on [T, C] sequences.
#pragma once

#include "bpc/core/tensor.hpp"
#include "bpc/core/weights.hpp"
#include "bpc/nn/gemm.hpp"

namespace bpc::nn {

/// PyTorch nn.Conv1d (groups = 1, zero padding) applied to a sequence in bpc's layout: input [T, C_in]
/// (rows = frames; PyTorch's [C_in, T] transposed), output [T_out, C_out]. Parameters `weight [out, in, k]`,
/// optional `bias [out]`; WeightMap::take_conv1d converts the weight once to [k * in, out]. forward builds
/// an im2col matrix [T_out, k * in] (row t = the k input frames it sees, each C_in wide) and does one
/// gemm_packed (the weight is packed at load time; nn/gemm.hpp) with the bias fused.
class Conv1d {
 public:
  /// Reusable im2col buffer.
  struct Scratch {
    Mat cols;  ///< [T_out, k * C_in]
  };

  Conv1d() = default;
  /// Loads `weight` (and `bias`) from `w` scoped to this module.
  Conv1d(WeightMap w, std::int64_t in_channels, std::int64_t out_channels, std::int64_t kernel_size,
         std::int64_t stride = 1, std::int64_t padding = 0, std::int64_t dilation = 1, bool bias = true)
      : in_(in_channels), out_(out_channels), k_(kernel_size), stride_(stride), pad_(padding), dil_(dilation) {
    BPC_CHECK(stride >= 1 && dilation >= 1 && padding >= 0 && kernel_size >= 1, "Conv1d '", w.prefix(),
              "': bad geometry (kernel ", kernel_size, ", stride ", stride, ", padding ", padding, ", dilation ",
              dilation, ")");
    w_ = PackedWeight(w.take_conv1d("weight", out_channels, in_channels, kernel_size));
    if (bias) b_ = w.take_vec("bias", out_channels).transpose();
  }

  /// Output length for an input of T frames: floor((T + 2 pad - dil (k - 1) - 1) / stride) + 1.
  std::int64_t out_len(std::int64_t t) const { return (t + 2 * pad_ - dil_ * (k_ - 1) - 1) / stride_ + 1; }

  /// y [T_out, C_out] = conv(x [T, C_in]); y must not alias x.
  void forward(const MatRef& x, Mat& y, Scratch& s) const {
    BPC_CHECK(x.cols() == in_, "Conv1d: input has ", x.cols(), " channels (columns), expected ", in_);
    const std::int64_t t_in = x.rows(), t_out = out_len(t_in);
    BPC_CHECK(t_out >= 1, "Conv1d: input of ", t_in, " frames is shorter than the receptive field ",
              dil_ * (k_ - 1) + 1, " (padding ", pad_, ")");
    s.cols.resize(t_out, k_ * in_);
    for (std::int64_t t = 0; t < t_out; ++t) {
      for (std::int64_t j = 0; j < k_; ++j) {
        const std::int64_t src = t * stride_ + j * dil_ - pad_;
        auto dst = s.cols.block(t, j * in_, 1, in_);
        if (src >= 0 && src < t_in) dst = x.row(src);
        else dst.setZero();
      }
    }
    y.resize(t_out, out_);
    gemm_packed(rows_of(s.cols), t_out, w_.view(), b_.size() ? b_.data() : nullptr, y.data(), y.outerStride());
  }

  std::int64_t in_channels() const { return in_; }
  std::int64_t out_channels() const { return out_; }
  std::int64_t kernel_size() const { return k_; }

 private:
  std::int64_t in_ = 0, out_ = 0, k_ = 1, stride_ = 1, pad_ = 0, dil_ = 1;
  PackedWeight w_;  // [k * in, out], packed
  RowVec b_;        // [out] or empty
};

}  // namespace bpc::nn
