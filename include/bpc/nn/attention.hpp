// bpc/nn/attention.hpp - multi-head scaled dot-product attention (self and cross).
#pragma once

#include <algorithm>
#include <cmath>
#include <vector>

#include "bpc/core/tensor.hpp"
#include "bpc/core/weights.hpp"
#include "bpc/nn/activations.hpp"
#include "bpc/nn/gemm.hpp"
#include "bpc/nn/linear.hpp"

namespace bpc::nn {

/// bpc_ref.nn.MultiheadAttention: separate `q_proj`, `k_proj`, `v_proj`, `out_proj` Linears (with bias).
/// At load time the three input projections are fused into one packed weight [d, 3 dp] (column groups q | k | v,
/// each dp = d rounded up to the GEMM's panel width, zero-padded; dp = d at the paper's d 256), so
/// self-attention projects with one GEMM and cross-attention with two (q from x, k|v from memory) on panel-
/// aligned column ranges of the same packing. The attention core (q_h k_h^T and softmax v_h per head) runs on
/// the same micro-kernel, with k_h^T and v_h packed per call into the scratch's reused buffers.
/// Heads run in parallel (OpenMP); each head's result depends only on its own data, so output does not
/// depend on the thread count.
class MultiheadAttention {
 public:
  /// Checks a key-padding mask (nullable) of `keys` keys: one entry per key and at least one key kept. The
  /// row-block calls below assume it was called (nothing may throw inside their parallel regions).
  static void check_key_padding_mask(const Mask* m, Eigen::Index keys, const char* what) {
    if (!m) return;
    BPC_CHECK(static_cast<Eigen::Index>(m->size()) == keys, "MultiheadAttention: ", what, " has ", m->size(),
              " entries for ", keys, " keys");
    bool any = false;
    for (auto v : *m) any |= (v == 0);
    BPC_CHECK(any, "MultiheadAttention: every key of the ", what, " is masked");
  }

  /// One head's buffers (score matrix and its packed operands).
  struct HeadScratch {
    Mat scores;                ///< [Tq, Tk rounded up to 16]: every row 64-byte aligned (see attend_head)
    std::vector<float> keys;   ///< k_h^T [dh, Tk], packed
    std::vector<float> values; ///< v_h [Tk, dh], packed
  };
  /// Reusable buffers for one call at a time; sized on first use, no allocation afterwards while shapes stay.
  struct Scratch {
    Mat qkv;                        ///< [Tq, 3 dp] (self) or q [Tq, dp]
    Mat kv;                         ///< [Tk, 2 dp] (cross only)
    Mat ctx;                        ///< [Tq, d] concatenated head outputs
    std::vector<HeadScratch> heads; ///< one per head (heads run in parallel)
  };

  MultiheadAttention() = default;
  /// Loads the four projections from `w` (scoped to this module); d_model % n_heads must be 0.
  MultiheadAttention(WeightMap w, std::int64_t d_model, std::int64_t n_heads)
      : d_(d_model), dp_((d_model + kPanel - 1) / kPanel * kPanel), h_(n_heads) {
    BPC_CHECK(n_heads > 0 && d_model % n_heads == 0, "MultiheadAttention '", w.prefix(), "': d_model ", d_model,
              " is not divisible by n_heads ", n_heads);
    Mat w_in = Mat::Zero(d_, 3 * dp_);
    b_in_ = RowVec::Zero(3 * dp_);
    const char* names[3] = {"q_proj.", "k_proj.", "v_proj."};
    for (int i = 0; i < 3; ++i) {
      w_in.middleCols(i * dp_, d_) = w.take_linear(std::string(names[i]) + "weight", d_, d_);
      b_in_.segment(i * dp_, d_) = w.take_vec(std::string(names[i]) + "bias", d_).transpose();
    }
    w_in_ = PackedWeight(w_in);
    out_proj_ = Linear(w.scope("out_proj."), d_, d_);
  }

  /// Self-attention: y = MHA(x, x, x) for x [T, d]; `key_padding_mask` (nullable, T entries, nonzero =
  /// padded key). y [T, d] must not alias x.
  void self_forward(const MatRef& x, const Mask* key_padding_mask, Mat& y, Scratch& s) const {
    check_in(x, "query");
    s.qkv.resize(x.rows(), 3 * dp_);
    self_qkv_rows(x, s.qkv, 0, x.rows());
    y.resize(x.rows(), d_);
    attend(s.qkv.leftCols(d_), s.qkv.middleCols(dp_, d_), s.qkv.middleCols(2 * dp_, d_), key_padding_mask, y, s);
  }

  /// Cross-attention: y = MHA(x, memory, memory) for x [Tq, d], memory [Tk, d]; `key_padding_mask`
  /// (nullable, Tk entries) masks memory rows. y [Tq, d] must not alias x or memory.
  void cross_forward(const MatRef& x, const MatRef& memory, const Mask* key_padding_mask, Mat& y, Scratch& s) const {
    check_in(x, "query");
    check_in(memory, "memory");
    project_cross(x, memory, s.qkv, s.kv);
    y.resize(x.rows(), d_);
    attend(s.qkv.leftCols(d_), s.kv.leftCols(d_), s.kv.middleCols(dp_, d_), key_padding_mask, y, s);
  }

  // ---- row-block API (SkipTransformer's row-parallel forward: each thread owns a block of query rows) ----
  /// Per-thread buffers of the row-block calls.
  struct RowScratch {
    Mat q;          ///< cross: [n, dp] queries of the block
    Mat kv;         ///< cross: [Tk, 2 dp] keys | values of the memory
    Mat ctx;        ///< [n, d] head outputs
    HeadScratch self, cross;  ///< one head at a time; separate: other shapes, no re-allocation
  };
  /// Columns of the fused projection qkv [T, qkv_cols()] (q at 0, k at dp, v at 2 dp).
  std::int64_t qkv_cols() const { return 3 * dp_; }
  /// Rows [r0, r0 + n) of the fused projection qkv [T, qkv_cols()] (sized by the caller) of x [T, d].
  void self_qkv_rows(const MatRef& x, Mat& qkv, Eigen::Index r0, Eigen::Index n) const {
    gemm_packed(rows_of(x.middleRows(r0, n)), n, w_in_.view(), b_in_.data(), qkv.row(r0).data(), qkv.outerStride());
  }
  /// Self-attention of query rows [r0, r0 + n), given every row of qkv (heads serial), written into y [n, d]
  /// through `ep` (Epilogue::kAdd: y += attention, the residual connection). The mask must have been
  /// validated (size, at least one key kept).
  /// `segment` > 0: the rows are a batch of sequences of `segment` rows each (qkv.rows() a multiple of it), and
  /// a query row attends only to the keys of its own sequence (block-diagonal attention; e.g. the
  /// classifier-free-guidance pair in one pass); the mask must then be null. 0 = one sequence.
  void self_attend_rows(const Mat& qkv, Eigen::Index r0, Eigen::Index n, const Mask* mask, Eigen::Ref<Mat> y,
                        RowScratch& s, Epilogue ep = Epilogue::kStore, Eigen::Index segment = 0) const {
    s.ctx.resize(n, d_);
    const Eigen::Index seg = segment > 0 ? segment : qkv.rows();
    // The query rows [r0, r0 + n) cut into the pieces that lie inside one sequence.
    for (Eigen::Index a = r0; a < r0 + n;) {
      const Eigen::Index k0 = a / seg * seg, b = std::min(r0 + n, k0 + seg);
      for (std::int64_t h = 0; h < h_; ++h)
        attend_head(qkv.middleRows(a, b - a).leftCols(d_), qkv.middleRows(k0, seg).middleCols(dp_, d_),
                    qkv.middleRows(k0, seg).middleCols(2 * dp_, d_), mask, h, s.self,
                    s.ctx.row(a - r0).data(), s.ctx.outerStride());
      a = b;
    }
    out_proj_.forward_into(s.ctx, y, ep);
  }
  /// Cross-attention of query rows x [n, d] against memory [Tk, d] (validated mask), written into y [n, d]
  /// through `ep`. y may be x itself (x is only read by the query projection, before y is written).
  void cross_rows(const MatRef& x, const MatRef& memory, const Mask* mask, Eigen::Ref<Mat> y, RowScratch& s,
                  Epilogue ep = Epilogue::kStore) const {
    project_cross(x, memory, s.q, s.kv);
    s.ctx.resize(x.rows(), d_);
    for (std::int64_t h = 0; h < h_; ++h)
      attend_head(s.q.leftCols(d_), s.kv.leftCols(d_), s.kv.middleCols(dp_, d_), mask, h, s.cross, s.ctx.data(),
                  s.ctx.outerStride());
    out_proj_.forward_into(s.ctx, y, ep);
  }

  std::int64_t d_model() const { return d_; }
  std::int64_t n_heads() const { return h_; }

 private:
  std::int64_t d_ = 0, dp_ = 0, h_ = 1;
  PackedWeight w_in_;  // [d, 3 dp] = [Wq^T | Wk^T | Wv^T], each group zero-padded to dp columns
  RowVec b_in_;        // [3 dp]
  Linear out_proj_;

  void check_in(const MatRef& x, const char* what) const {
    BPC_CHECK(x.cols() == d_, "MultiheadAttention: ", what, " has ", x.cols(), " columns, expected d_model ", d_);
  }

  // q [Tq, dp] = x Wq^T + bq, kv [Tk, 2 dp] = memory [Wk^T | Wv^T] + [bk | bv] (panel-aligned column ranges).
  void project_cross(const MatRef& x, const MatRef& memory, Mat& q, Mat& kv) const {
    q.resize(x.rows(), dp_);
    gemm_packed(rows_of(x), x.rows(), w_in_.cols(0, dp_), b_in_.data(), q.data(), q.outerStride());
    kv.resize(memory.rows(), 2 * dp_);
    gemm_packed(rows_of(memory), memory.rows(), w_in_.cols(dp_, 2 * dp_), b_in_.data() + dp_, kv.data(),
                kv.outerStride());
  }

  // Head h: sc = softmax(q_h k_h^T / sqrt(dh)) (masked keys excluded), the columns of head h of ctx (row-major
  // [Tq, d] at `ctx`, row stride `ld_ctx`) = sc v_h.
  // The score rows start 64-byte aligned whatever Tk: Eigen's vectorised row reductions in the softmax peel
  // by alignment, so the row-parallel stack (each thread its own buffer, rows at other offsets) rounds every
  // row exactly as one thread does.
  void attend_head(const MatRef& q, const MatRef& k, const MatRef& v, const Mask* mask, std::int64_t h,
                   HeadScratch& s, float* ctx, Eigen::Index ld_ctx) const {
    const Eigen::Index dh = d_ / h_, tq = q.rows(), tk = k.rows(), ld = (tk + 15) / 16 * 16;
    const PanelsView kt = pack_panels(k.data() + h * dh, k.outerStride(), dh, tk, /*transposed=*/true, s.keys);
    s.scores.resize(tq, ld);
    gemm_packed({q.data() + h * dh, q.outerStride(), dh}, tq, kt, nullptr, s.scores.data(), ld);
    softmax_rows_(s.scores.leftCols(tk), 1.0f / std::sqrt(static_cast<float>(dh)), mask);
    const PanelsView vh = pack_panels(v.data() + h * dh, v.outerStride(), tk, dh, /*transposed=*/false, s.values);
    gemm_packed({s.scores.data(), ld, tk}, tq, vh, nullptr, ctx + h * dh, ld_ctx);
  }

  // softmax(q k^T / sqrt(dh)) v per head (in parallel), then the output projection into y [Tq, d].
  void attend(const MatRef& q, const MatRef& k, const MatRef& v, const Mask* mask, Mat& y, Scratch& s) const {
    const Eigen::Index tq = q.rows(), tk = k.rows(), dh = d_ / h_;
    BPC_CHECK(tk > 0, "MultiheadAttention: no keys");
    check_key_padding_mask(mask, tk, "key_padding_mask");  // a throw inside the parallel loop would terminate
    if (static_cast<std::int64_t>(s.heads.size()) != h_) s.heads.resize(h_);
    s.ctx.resize(tq, d_);
#pragma omp parallel for schedule(static) if (h_ > 1 && tq * tk * dh > 32768)
    for (std::int64_t h = 0; h < h_; ++h) attend_head(q, k, v, mask, h, s.heads[h], s.ctx.data(), s.ctx.outerStride());
    out_proj_.forward_into(s.ctx, y);
  }
};

}  // namespace bpc::nn
