// bpc/core/tensor.hpp - the matrix types every kernel works on, and a small N-d float tensor.
//
// Conventions: a sequence is a row-major matrix [T, d] (one row per frame or token). Kernels process one
// sequence at a time (no batch dimension); the denoiser stacks a classifier-free-guidance pair row-wise and
// runs it as one pass (SkipTransformer::forward_'s `segment`, Denoiser::forward with two text rows).
#pragma once

#include <Eigen/Core>

#include <cstdint>
#include <string>
#include <vector>

#include "bpc/core/error.hpp"

namespace bpc {

/// Row-major float matrix: sequences [T, d], weights in kernel layout.
using Mat = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
/// Column float vector (biases, norm parameters).
using Vec = Eigen::VectorXf;
/// Row float vector.
using RowVec = Eigen::Matrix<float, 1, Eigen::Dynamic, Eigen::RowMajor>;
/// Non-owning views over contiguous row-major float storage.
using MatMap = Eigen::Map<Mat>;
using ConstMatMap = Eigen::Map<const Mat>;
/// Read-only reference that binds a Mat or a row/column block of one without copying.
using MatRef = Eigen::Ref<const Mat>;
/// Key-padding mask for one sequence: one entry per key, nonzero = padded (ignored) key.
using Mask = std::vector<std::uint8_t>;

/// Shape of an N-d array (numpy order, C layout).
using Shape = std::vector<std::int64_t>;

/// Formats a shape as "[2, 3, 4]" (used in every shape error message).
inline std::string shape_str(const Shape& s) {
  std::string out = "[";
  for (size_t i = 0; i < s.size(); ++i) {
    if (i) out += ", ";
    out += std::to_string(s[i]);
  }
  return out + "]";
}

/// Number of elements of a shape (1 for a 0-d scalar).
inline std::int64_t shape_numel(const Shape& s) {
  std::int64_t n = 1;
  for (auto d : s) n *= d;
  return n;
}

/// Owning N-d float32 tensor in C order; what WeightMap::take returns for arbitrary ranks.
struct Tensor {
  Shape shape;              ///< numpy shape
  std::vector<float> data;  ///< C-order values, shape_numel(shape) of them

  /// Number of dimensions.
  size_t ndim() const { return shape.size(); }
  /// Copies a 2-d tensor into a Mat [shape[0], shape[1]]; a 1-d tensor becomes [1, n].
  Mat mat() const {
    BPC_CHECK(ndim() == 1 || ndim() == 2, "Tensor::mat: need a 1-d or 2-d tensor, got shape ", shape_str(shape));
    const Eigen::Index r = ndim() == 2 ? shape[0] : 1, c = ndim() == 2 ? shape[1] : shape[0];
    return ConstMatMap(data.data(), r, c);
  }
  /// Copies a tensor of any shape into a flat vector.
  Vec vec() const { return Eigen::Map<const Vec>(data.data(), static_cast<Eigen::Index>(data.size())); }
};

}  // namespace bpc
