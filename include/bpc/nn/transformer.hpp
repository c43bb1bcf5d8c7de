// bpc/nn/transformer.hpp - post-norm transformer layers and the MLD / MotionLCM skip transformer.
#pragma once

#include <algorithm>
#include <exception>
#include <vector>

#include "bpc/core/tensor.hpp"
#include "bpc/core/weights.hpp"
#include "bpc/nn/activations.hpp"
#include "bpc/nn/attention.hpp"
#include "bpc/nn/layer_norm.hpp"
#include "bpc/nn/linear.hpp"
#include "bpc/nn/parallel.hpp"

namespace bpc::nn {

/// One post-norm transformer layer; EncoderLayer and DecoderLayer fix `decoder`.
///   encoder: x = norm1(x + self_attn(x)); x = norm2(x + linear2(gelu(linear1(x))))
///   decoder: x = norm1(x + self_attn(x)); x = norm2(x + cross_attn(x, memory)); x = norm3(x + ff(x))
/// Parameter names as bpc_ref.nn.EncoderLayer / DecoderLayer.
class TransformerLayer {
 public:
  /// Per-thread buffers of the row-block calls (SkipTransformer's row-parallel forward).
  struct RowScratch {
    MultiheadAttention::RowScratch attn;
    Mat h;  ///< [n, ff] feed-forward hidden of the block
  };
  /// Buffers of forward_ (one call at a time).
  struct Scratch {
    Mat qkv;       ///< [T, qkv_cols()] self-attention projections
    RowScratch rows;
  };

  TransformerLayer() = default;
  /// Loads the layer from `w` scoped to it (e.g. w.scope("input_blocks.0.")).
  TransformerLayer(WeightMap w, std::int64_t d_model, std::int64_t n_heads, std::int64_t ff_size, bool decoder)
      : decoder_(decoder),
        self_attn_(w.scope("self_attn."), d_model, n_heads),
        norm1_(w.scope("norm1."), d_model),
        linear1_(w.scope("linear1."), d_model, ff_size),
        linear2_(w.scope("linear2."), ff_size, d_model),
        norm2_(w.scope("norm2."), d_model) {
    if (decoder) {
      cross_attn_ = MultiheadAttention(w.scope("cross_attn."), d_model, n_heads);
      norm3_ = LayerNorm(w.scope("norm3."), d_model);
    }
  }

  /// Runs the layer on x [T, d] in place. `memory` [Tk, d] is required by decoder layers and ignored by
  /// encoder layers; masks are nullable (nonzero = padded): `key_padding_mask` over x's rows,
  /// `memory_key_padding_mask` over memory's rows. The row-block steps below on all rows at once.
  void forward_(Mat& x, const Mat* memory, const Mask* key_padding_mask, const Mask* memory_key_padding_mask,
                Scratch& s) const {
    BPC_CHECK(x.rows() > 0 && x.cols() == self_attn_.d_model(), "TransformerLayer: input is [", x.rows(), ", ",
              x.cols(), "], expected [T > 0, ", self_attn_.d_model(), "]");
    MultiheadAttention::check_key_padding_mask(key_padding_mask, x.rows(), "key_padding_mask");
    if (decoder_) {
      BPC_CHECK(memory != nullptr, "DecoderLayer: memory is required");
      BPC_CHECK(memory->cols() == x.cols() && memory->rows() > 0, "DecoderLayer: memory is [", memory->rows(), ", ",
                memory->cols(), "], expected [Tk > 0, ", x.cols(), "]");
      MultiheadAttention::check_key_padding_mask(memory_key_padding_mask, memory->rows(), "memory_key_padding_mask");
    }
    s.qkv.resize(x.rows(), qkv_cols());
    qkv_rows(x, s.qkv, 0, x.rows());
    rest_rows(x, s.qkv, memory, key_padding_mask, memory_key_padding_mask, 0, x.rows(), s.rows);
  }

  /// Columns of the self-attention projection buffer qkv.
  std::int64_t qkv_cols() const { return self_attn_.qkv_cols(); }
  /// Step 1 of forward_ on rows [r0, r0 + n): their self-attention projections into qkv [T, qkv_cols()].
  void qkv_rows(const Mat& x, Mat& qkv, Eigen::Index r0, Eigen::Index n) const {
    self_attn_.self_qkv_rows(x, qkv, r0, n);
  }
  /// Step 2 (after every row's qkv is ready): the rest of the layer for rows [r0, r0 + n) of x, in place.
  /// Shapes and masks must have been validated (forward_ and SkipTransformer::forward_ do). The residual
  /// adds and the GELU are the GEMMs' epilogues (out projections and linear2 add into x; linear1 applies GELU).
  /// `segment`: self-attention inside sequences of that many rows (MultiheadAttention::self_attend_rows).
  void rest_rows(Mat& x, const Mat& qkv, const Mat* memory, const Mask* key_padding_mask,
                 const Mask* memory_key_padding_mask, Eigen::Index r0, Eigen::Index n, RowScratch& s,
                 Eigen::Index segment = 0) const {
    auto xr = x.middleRows(r0, n);
    self_attn_.self_attend_rows(qkv, r0, n, key_padding_mask, xr, s.attn, Epilogue::kAdd, segment);
    norm1_.forward_rows_(x, r0, n);
    const LayerNorm* ff_norm = &norm2_;
    if (decoder_) {
      cross_attn_.cross_rows(xr, *memory, memory_key_padding_mask, xr, s.attn, Epilogue::kAdd);
      norm2_.forward_rows_(x, r0, n);
      ff_norm = &norm3_;
    }
    linear1_.forward(xr, s.h, Epilogue::kGelu);
    linear2_.forward_into(s.h, xr, Epilogue::kAdd);
    ff_norm->forward_rows_(x, r0, n);
  }

  bool is_decoder() const { return decoder_; }

 private:
  bool decoder_ = false;
  MultiheadAttention self_attn_;
  LayerNorm norm1_;
  Linear linear1_, linear2_;
  LayerNorm norm2_;
  MultiheadAttention cross_attn_;  // decoder only
  LayerNorm norm3_;                // decoder only
};

/// bpc_ref.nn.EncoderLayer: self_attn, norm1, linear1, linear2, norm2.
struct EncoderLayer : TransformerLayer {
  EncoderLayer(WeightMap w, std::int64_t d_model, std::int64_t n_heads, std::int64_t ff_size)
      : TransformerLayer(std::move(w), d_model, n_heads, ff_size, false) {}
};

/// bpc_ref.nn.DecoderLayer: self_attn, norm1, cross_attn, norm2, linear1, linear2, norm3.
struct DecoderLayer : TransformerLayer {
  DecoderLayer(WeightMap w, std::int64_t d_model, std::int64_t n_heads, std::int64_t ff_size)
      : TransformerLayer(std::move(w), d_model, n_heads, ff_size, true) {}
};

/// Sizes of a skip transformer (from the model's config.json, never constants).
struct SkipTransformerConfig {
  std::int64_t d_model = 256;
  std::int64_t n_heads = 4;
  std::int64_t ff_size = 1024;
  std::int64_t n_layers = 9;  ///< odd: (n-1)/2 input blocks, a middle block, (n-1)/2 output blocks
  bool decoder = false;       ///< decoder layers (cross-attention to memory) instead of encoder layers
  bool final_norm = true;     ///< a final LayerNorm `norm`
};

/// bpc_ref.nn.SkipTransformer: `input_blocks.{i}`, `middle_block`, `output_blocks.{i}`, `linear_blocks.{i}`
/// (Linear(2d -> d) on cat(x, popped skip)), optional `norm`. Block index l = 0..n_layers-1 runs the input
/// blocks, the middle block, then the output blocks; a ControlNet residual r[l] is added to block l's output
/// (for input blocks before the skip is pushed).
class SkipTransformer {
 public:
  /// Buffers for one forward at a time (per thread / per context).
  struct Scratch {
    std::vector<Mat> skips;  ///< the skip stack, (n_layers - 1) / 2 entries [T, d]
    Mat qkv[2];              ///< [T, qkv_cols] self-attention projections, alternating between layers
    Mat a;                   ///< [T, d] skip-linear output
    std::vector<TransformerLayer::RowScratch> rows;  ///< one per thread
  };

  /// A thread gets at least this many rows (fewer rows: the stack runs on one thread).
  static constexpr Eigen::Index kMinRowsPerThread = 32;

  SkipTransformer() = default;
  /// Loads every block from `w` scoped to this module (e.g. w.scope("denoiser.")).
  SkipTransformer(WeightMap w, const SkipTransformerConfig& c) : cfg_(c) {
    BPC_CHECK(c.n_layers >= 1 && c.n_layers % 2 == 1, "SkipTransformer '", w.prefix(),
              "': needs an odd number of layers, got ", c.n_layers);
    const std::int64_t n_side = (c.n_layers - 1) / 2;
    auto layer = [&](const std::string& p) {
      return TransformerLayer(w.scope(p), c.d_model, c.n_heads, c.ff_size, c.decoder);
    };
    for (std::int64_t i = 0; i < n_side; ++i) input_.push_back(layer("input_blocks." + std::to_string(i) + "."));
    middle_ = layer("middle_block.");
    for (std::int64_t i = 0; i < n_side; ++i) {
      output_.push_back(layer("output_blocks." + std::to_string(i) + "."));
      linear_.emplace_back(w.scope("linear_blocks." + std::to_string(i) + "."), 2 * c.d_model, c.d_model);
    }
    if (c.final_norm) norm_ = LayerNorm(w.scope("norm."), c.d_model);
  }

  /// Runs the stack on x [T, d] in place.
  /// - memory [Tk, d]: cross-attention input (decoder variant; ignored by the encoder variant).
  /// - key_padding_mask (T entries) / memory_key_padding_mask (Tk entries): nullable, nonzero = padded.
  /// - residuals: nullable; n_layers matrices, each [T, d] or empty (= no residual for that block).
  /// - blocks: nullable; receives the n_layers block outputs (after their residuals, before the final norm).
  /// - segment: 0, or x holds a batch of x.rows() / segment sequences of `segment` rows each that run as one
  ///   (every row-wise product on all rows, self-attention block-diagonal); encoder variant, no mask. Each
  ///   sequence's rows come out as that sequence alone would give them, up to the order of float sums.
  void forward_(Mat& x, const Mat* memory, const Mask* key_padding_mask, const Mask* memory_key_padding_mask,
                const std::vector<Mat>* residuals, std::vector<Mat>* blocks, Scratch& s,
                Eigen::Index segment = 0) const {
    BPC_CHECK(x.cols() == cfg_.d_model, "SkipTransformer: input has ", x.cols(), " columns, expected ", cfg_.d_model);
    if (residuals) {
      BPC_CHECK(static_cast<std::int64_t>(residuals->size()) == cfg_.n_layers, "SkipTransformer: got ",
                residuals->size(), " residuals for ", cfg_.n_layers, " blocks");
      for (const Mat& r : *residuals)
        BPC_CHECK(r.size() == 0 || (r.rows() == x.rows() && r.cols() == x.cols()), "SkipTransformer: residual is [",
                  r.rows(), ", ", r.cols(), "], expected [", x.rows(), ", ", x.cols(), "]");
    }
    const Eigen::Index T = x.rows(), d = cfg_.d_model;
    BPC_CHECK(T > 0, "SkipTransformer: empty input");
    BPC_CHECK(segment >= 0 && (segment == 0 || (T % segment == 0 && !cfg_.decoder && key_padding_mask == nullptr)),
              "SkipTransformer: a batch of sequences of ", segment, " rows needs an encoder stack, no mask and a "
              "multiple of ", segment, " rows, got ", T);
    // Everything that can fail is checked here: nothing may throw inside the parallel region.
    const auto check_mask = MultiheadAttention::check_key_padding_mask;
    check_mask(key_padding_mask, T, "key_padding_mask");
    if (cfg_.decoder) {
      BPC_CHECK(memory != nullptr, "DecoderLayer: memory is required");
      BPC_CHECK(memory->cols() == d && memory->rows() > 0, "SkipTransformer: memory is [", memory->rows(), ", ",
                memory->cols(), "], expected [Tk > 0, ", d, "]");
      check_mask(memory_key_padding_mask, memory->rows(), "memory_key_padding_mask");
    }
    if (blocks && static_cast<std::int64_t>(blocks->size()) != cfg_.n_layers) blocks->resize(cfg_.n_layers);
    if (blocks)
      for (Mat& b : *blocks) b.resize(T, d);
    if (s.skips.size() != input_.size()) s.skips.resize(input_.size());
    for (Mat& m : s.skips) m.resize(T, d);
    for (Mat& m : s.qkv) m.resize(T, middle_.qkv_cols());
    s.a.resize(T, d);
    // Row-parallel: thread i owns rows [i T / n, (i + 1) T / n) of every block; rows only meet in attention,
    // so one barrier per layer (after the qkv projections, double-buffered across layers) is all the
    // synchronisation; products inside run single-threaded (inside a parallel region). Too few rows for that
    // (the 18-token denoiser): one thread runs the stack and the others help with the tiles of its large
    // products (with_product_team, nn/gemm.hpp: no barrier per product).
    const int want = static_cast<int>(std::max<Eigen::Index>(
        1, std::min<Eigen::Index>(available_threads(), T / kMinRowsPerThread)));
    if (static_cast<int>(s.rows.size()) < want) s.rows.resize(static_cast<size_t>(want));
    auto body = [&](int tid, int nt) {
      const Eigen::Index r0 = tid * T / nt, n = (tid + 1) * T / nt - r0;
      TransformerLayer::RowScratch& rs = s.rows[static_cast<size_t>(tid)];
      std::int64_t l = 0;
      auto run_layer = [&](const TransformerLayer& layer) {
        const Mat& qkv = s.qkv[l & 1];
        layer.qkv_rows(x, s.qkv[l & 1], r0, n);
        if (nt > 1) {
#pragma omp barrier
        }
        layer.rest_rows(x, qkv, memory, key_padding_mask, memory_key_padding_mask, r0, n, rs, segment);
        if (residuals && (*residuals)[l].size()) x.middleRows(r0, n) += (*residuals)[l].middleRows(r0, n);
        if (blocks) (*blocks)[l].middleRows(r0, n) = x.middleRows(r0, n);
        ++l;
      };
      for (size_t i = 0; i < input_.size(); ++i) {
        run_layer(input_[i]);
        s.skips[i].middleRows(r0, n) = x.middleRows(r0, n);
      }
      run_layer(middle_);
      for (size_t i = 0; i < output_.size(); ++i) {
        auto a = s.a.middleRows(r0, n);
        linear_[i].forward_concat_into(x.middleRows(r0, n), s.skips[input_.size() - 1 - i].middleRows(r0, n), a);
        x.middleRows(r0, n) = a;
        run_layer(output_[i]);
      }
      if (cfg_.final_norm) norm_.forward_rows_(x, r0, n);
    };
#ifdef _OPENMP
    if (want > 1) {
#pragma omp parallel num_threads(want)
      body(omp_get_thread_num(), omp_get_num_threads());
      return;
    }
#endif
    with_product_team(available_threads(), [&] { body(0, 1); });
  }

  const SkipTransformerConfig& config() const { return cfg_; }

 private:
  SkipTransformerConfig cfg_;
  std::vector<TransformerLayer> input_, output_;
  TransformerLayer middle_;
  std::vector<Linear> linear_;
  LayerNorm norm_;
};

}  // namespace bpc::nn
