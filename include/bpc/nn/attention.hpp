// bpc/nn/attention.hpp - multi-head scaled dot-product attention (self and cross).
#pragma once

#include <cmath>
#include <vector>

#include "bpc/core/tensor.hpp"
#include "bpc/core/weights.hpp"
#include "bpc/nn/activations.hpp"

namespace bpc::nn {

/// bpc_ref.nn.MultiheadAttention: separate `q_proj`, `k_proj`, `v_proj`, `out_proj` Linears (with bias).
/// At load time the three input projections are fused into one [d, 3d] weight (columns q | k | v), so
/// self-attention projects with one GEMM and cross-attention with two (q from x, k|v from memory).
/// Heads run in parallel (OpenMP); each head's result depends only on its own data, so output does not
/// depend on the thread count.
class MultiheadAttention {
 public:
  /// Reusable buffers for one call at a time; sized on first use, no allocation afterwards while shapes stay.
  struct Scratch {
    Mat qkv;                  ///< [Tq, 3d] (self) or q [Tq, d]
    Mat kv;                   ///< [Tk, 2d] (cross only)
    Mat ctx;                  ///< [Tq, d] concatenated head outputs
    std::vector<Mat> scores;  ///< per head [Tq, Tk]
  };

  MultiheadAttention() = default;
  /// Loads the four projections from `w` (scoped to this module); d_model % n_heads must be 0.
  MultiheadAttention(WeightMap w, std::int64_t d_model, std::int64_t n_heads) : d_(d_model), h_(n_heads) {
    BPC_CHECK(n_heads > 0 && d_model % n_heads == 0, "MultiheadAttention '", w.prefix(), "': d_model ", d_model,
              " is not divisible by n_heads ", n_heads);
    w_in_.resize(d_, 3 * d_);
    b_in_.resize(3 * d_);
    const char* names[3] = {"q_proj.", "k_proj.", "v_proj."};
    for (int i = 0; i < 3; ++i) {
      w_in_.middleCols(i * d_, d_) = w.take_linear(std::string(names[i]) + "weight", d_, d_);
      b_in_.segment(i * d_, d_) = w.take_vec(std::string(names[i]) + "bias", d_).transpose();
    }
    w_out_ = w.take_linear("out_proj.weight", d_, d_);
    b_out_ = w.take_vec("out_proj.bias", d_).transpose();
  }

  /// Self-attention: y = MHA(x, x, x) for x [T, d]; `key_padding_mask` (nullable, T entries, nonzero =
  /// padded key). y [T, d] must not alias x.
  void self_forward(const MatRef& x, const Mask* key_padding_mask, Mat& y, Scratch& s) const {
    check_in(x, "query");
    s.qkv.resize(x.rows(), 3 * d_);
    s.qkv.noalias() = x * w_in_;
    s.qkv.rowwise() += b_in_;
    attend(s.qkv.leftCols(d_), s.qkv.middleCols(d_, d_), s.qkv.rightCols(d_), key_padding_mask, y, s);
  }

  /// Cross-attention: y = MHA(x, memory, memory) for x [Tq, d], memory [Tk, d]; `key_padding_mask`
  /// (nullable, Tk entries) masks memory rows. y [Tq, d] must not alias x or memory.
  void cross_forward(const MatRef& x, const MatRef& memory, const Mask* key_padding_mask, Mat& y, Scratch& s) const {
    check_in(x, "query");
    check_in(memory, "memory");
    s.qkv.resize(x.rows(), d_);
    s.qkv.noalias() = x * w_in_.leftCols(d_);
    s.qkv.rowwise() += b_in_.head(d_);
    s.kv.resize(memory.rows(), 2 * d_);
    s.kv.noalias() = memory * w_in_.rightCols(2 * d_);
    s.kv.rowwise() += b_in_.tail(2 * d_);
    attend(s.qkv, s.kv.leftCols(d_), s.kv.rightCols(d_), key_padding_mask, y, s);
  }

  // ---- row-block API (SkipTransformer's row-parallel forward: each thread owns a block of query rows) ----
  /// Per-thread buffers of the row-block calls.
  struct RowScratch {
    Mat q;    ///< cross: [n, d] queries of the block
    Mat kv;   ///< cross: [Tk, 2d] keys | values of the memory
    Mat sc;   ///< [n, T] self-attention scores of one head
    Mat scx;  ///< [n, Tk] cross-attention scores (separate: no re-allocation between the two)
    Mat ctx;  ///< [n, d] head outputs
  };
  /// Rows [r0, r0 + n) of the fused projection qkv [T, 3d] (sized by the caller) of x [T, d].
  void self_qkv_rows(const Mat& x, Mat& qkv, Eigen::Index r0, Eigen::Index n) const {
    auto out = qkv.middleRows(r0, n);
    out.noalias() = x.middleRows(r0, n) * w_in_;
    out.rowwise() += b_in_;
  }
  /// Self-attention output y [n, d] of query rows [r0, r0 + n), given every row of qkv (heads serial).
  /// The mask must have been validated (size, at least one key kept).
  void self_attend_rows(const Mat& qkv, Eigen::Index r0, Eigen::Index n, const Mask* mask, Mat& y,
                        RowScratch& s) const {
    attend_serial(qkv.middleRows(r0, n).leftCols(d_), qkv.middleCols(d_, d_), qkv.rightCols(d_), mask, y, s.sc, s);
  }
  /// Cross-attention output y [n, d] of query rows x [n, d] against memory [Tk, d] (validated mask).
  void cross_rows(const MatRef& x, const MatRef& memory, const Mask* mask, Mat& y, RowScratch& s) const {
    s.q.resize(x.rows(), d_);
    s.q.noalias() = x * w_in_.leftCols(d_);
    s.q.rowwise() += b_in_.head(d_);
    s.kv.resize(memory.rows(), 2 * d_);
    s.kv.noalias() = memory * w_in_.rightCols(2 * d_);
    s.kv.rowwise() += b_in_.tail(2 * d_);
    attend_serial(s.q, s.kv.leftCols(d_), s.kv.rightCols(d_), mask, y, s.scx, s);
  }

  std::int64_t d_model() const { return d_; }
  std::int64_t n_heads() const { return h_; }

 private:
  std::int64_t d_ = 0, h_ = 1;
  Mat w_in_;          // [d, 3d] = [Wq^T | Wk^T | Wv^T]
  RowVec b_in_;       // [3d]
  Mat w_out_;         // [d, d]
  RowVec b_out_;      // [d]

  void check_in(const MatRef& x, const char* what) const {
    BPC_CHECK(x.cols() == d_, "MultiheadAttention: ", what, " has ", x.cols(), " columns, expected d_model ", d_);
  }

  // attend() for one thread: heads in turn, one [tq, tk] score buffer.
  void attend_serial(const MatRef& q, const MatRef& k, const MatRef& v, const Mask* mask, Mat& y, Mat& sc,
                     RowScratch& s) const {
    s.ctx.resize(q.rows(), d_);
    for (std::int64_t h = 0; h < h_; ++h) attend_head(q, k, v, mask, h, sc, s.ctx);
    project_out(s.ctx, y);
  }

  // Head h: sc = softmax(q_h k_h^T / sqrt(dh)) (masked keys excluded), ctx's columns of head h = sc v_h.
  void attend_head(const MatRef& q, const MatRef& k, const MatRef& v, const Mask* mask, std::int64_t h, Mat& sc,
                   Mat& ctx) const {
    const Eigen::Index dh = d_ / h_;
    sc.resize(q.rows(), k.rows());
    sc.noalias() = q.middleCols(h * dh, dh) * k.middleCols(h * dh, dh).transpose();
    softmax_rows_(sc, 1.0f / std::sqrt(static_cast<float>(dh)), mask);
    ctx.middleCols(h * dh, dh).noalias() = sc * v.middleCols(h * dh, dh);
  }

  // y = ctx W_out + b_out (the output projection after the heads).
  void project_out(const Mat& ctx, Mat& y) const {
    y.resize(ctx.rows(), d_);
    y.noalias() = ctx * w_out_;
    y.rowwise() += b_out_;
  }

  // softmax(q k^T / sqrt(dh)) v per head, then the output projection.
  void attend(const MatRef& q, const MatRef& k, const MatRef& v, const Mask* mask, Mat& y, Scratch& s) const {
    const Eigen::Index tq = q.rows(), tk = k.rows(), dh = d_ / h_;
    BPC_CHECK(tk > 0, "MultiheadAttention: no keys");
    if (mask)
      BPC_CHECK(static_cast<Eigen::Index>(mask->size()) == tk, "MultiheadAttention: key_padding_mask has ",
                mask->size(), " entries for ", tk, " keys");
    if (static_cast<std::int64_t>(s.scores.size()) != h_) s.scores.resize(h_);
    s.ctx.resize(tq, d_);
    // A throw inside an OpenMP region would terminate: validate the mask before the parallel loop.
    if (mask) {
      bool any = false;
      for (auto m : *mask) any |= (m == 0);
      BPC_CHECK(any, "MultiheadAttention: every key is masked");
    }
#pragma omp parallel for schedule(static) if (h_ > 1 && tq * tk * dh > 32768)
    for (std::int64_t h = 0; h < h_; ++h) attend_head(q, k, v, mask, h, s.scores[h], s.ctx);
    project_out(s.ctx, y);
  }
};

}  // namespace bpc::nn
