// bpc/model/phase_extractor.hpp - the body-part phase extractor: one DeepPhase periodic autoencoder per
// body part (bpc_ref.phase.PhaseExtractor / models.PeriodicAutoencoder), paper sec. 4.2, eq. 5.
//
// extract() evaluates the PAE encoder on the window centred on every frame (edge replication, as
// models.centred_windows) and turns each latent curve into (A, F, S, B) with the FFT parameterisation.
//
// How it is fast. The first convolution (kernel N = window over an N-frame window, zero padding N/2) is the
// expensive one: C_in * hidden * N * N multiply-adds per window, T windows. All windows come from one padded
// sequence, so (1) the per-tap products G_i = padded * W_i are computed once for all frames (N small GEMMs),
// and (2) output frame j of window t, the sum of G_i over the taps i that stay inside the window, is a prefix
// (j >= N/2) or suffix (j < N/2) sum along the diagonal t + j of the tap products; those running sums are
// computed once, so each window's first convolution is N row copies. LayerNorm, ELU, the second convolution
// (one small GEMM + N * K row additions), the exact DFT (precomputed tables) and phase_fc run per window.
// Windows are independent and run in parallel (OpenMP over frames); results do not depend on the thread count.
#pragma once

#ifdef _OPENMP
#include <omp.h>
#endif

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "bpc/core/config.hpp"
#include "bpc/core/tensor.hpp"
#include "bpc/core/weights.hpp"
#include "bpc/model/model_config.hpp"
#include "bpc/nn/activations.hpp"
#include "bpc/nn/conv1d.hpp"
#include "bpc/phase/params.hpp"

namespace bpc::model {

/// One body part's periodic autoencoder. Tensors (models.PeriodicAutoencoder): enc_conv1 [hidden, C, N],
/// enc_norm1 (LayerNorm over the N frames of a window), enc_conv2 [K, hidden, N], phase_fc.{k} (Linear N -> 2),
/// dec_conv1 [hidden, K, N], dec_norm1, dec_conv2 [C, hidden, N]. With config norm "none" both LayerNorms are
/// the identity and enc_norm1.* / dec_norm1.* do not exist.
class PeriodicAutoencoder {
 public:
  /// Per-window buffers of the encoder (one per thread).
  struct WindowScratch {
    Mat e;             ///< first conv / norm / ELU [N, hidden]
    RowVec mean, inv;  ///< LayerNorm statistics [hidden]
    Mat h;             ///< second conv per-tap products [N * K, N]
    Mat l;             ///< latent curves, channel-major [K, N]
  };
  /// Decoder buffers.
  struct DecodeScratch {
    nn::Conv1d::Scratch c1, c2;
    Mat h;
  };

  PeriodicAutoencoder() = default;
  PeriodicAutoencoder(const PaeConfig& c, WeightMap w) : c_(c) {
    const std::int64_t n = c.window, cin = c.in_channels, hid = c.hidden, k = c.channels;
    half_ = n / 2;
    // enc_conv1 as W1 [C, N * hidden]: column block i = tap i (w[:, :, i]^T).
    const Mat w1 = w.take_conv1d("enc_conv1.weight", hid, cin, n);  // [N * C, hidden], row i * C + c
    w1_.resize(cin, n * hid);
    for (std::int64_t i = 0; i < n; ++i) w1_.middleCols(i * hid, hid) = w1.middleRows(i * cin, cin);
    b1_ = w.take_vec("enc_conv1.bias", hid).transpose();
    if (c.layer_norm) {
      g1_ = w.take_vec("enc_norm1.weight", n);
      be1_ = w.take_vec("enc_norm1.bias", n);
    }
    const Mat w2 = w.take_conv1d("enc_conv2.weight", k, hid, n);  // [N * hidden, K], row i * hidden + o
    w2_.resize(n * k, hid);                                        // [N * K, hidden], row i * K + q = w[q, :, i]
    for (std::int64_t i = 0; i < n; ++i) w2_.middleRows(i * k, k) = w2.middleRows(i * hid, hid).transpose();
    b2_ = w.take_vec("enc_conv2.bias", k);
    fc_w_.resize(k);
    fc_b_.resize(k);
    for (std::int64_t j = 0; j < k; ++j) {
      const std::string p = "phase_fc." + std::to_string(j) + ".";
      fc_w_[j] = w.take_mat(p + "weight", 2, n).cast<double>();
      fc_b_[j] = w.take_vec(p + "bias", 2).cast<double>();
    }
    dec_conv1_ = nn::Conv1d(w.scope("dec_conv1."), k, hid, n, 1, half_);
    if (c.layer_norm) {
      dec_g1_ = w.take_vec("dec_norm1.weight", n);
      dec_b1_ = w.take_vec("dec_norm1.bias", n);
    }
    dec_conv2_ = nn::Conv1d(w.scope("dec_conv2."), hid, cin, n, 1, half_);
    // DFT tables for bins 0..N/2 and the bin frequencies m / seconds, seconds = (N - 1) / fps.
    const std::int64_t nb = n / 2 + 1;
    cos_.resize(nb, n);
    sin_.resize(nb, n);
    const double two_pi = 2.0 * M_PI;
    for (std::int64_t m = 0; m < nb; ++m)
      for (std::int64_t j = 0; j < n; ++j) {
        const double a = two_pi * static_cast<double>((m * j) % n) / static_cast<double>(n);
        cos_(m, j) = static_cast<float>(std::cos(a));
        sin_(m, j) = static_cast<float>(std::sin(a));
      }
    const double seconds = static_cast<double>(n - 1) / c.fps;
    freqs_.resize(nb);
    for (std::int64_t m = 0; m < nb; ++m) freqs_[m] = static_cast<double>(m) / seconds;
    args_.resize(n);
    for (std::int64_t j = 0; j < n; ++j)
      args_[j] = -seconds / 2 + seconds * static_cast<double>(j) / static_cast<double>(n - 1);
  }

  /// Step 1 of the first convolution: per-tap products of every frame. `g` [N * R2, hidden], R2 = R + N - 1
  /// (R = padded.rows()): block i (rows i * R2 ..) holds N/2 zero rows, padded [R, C] * W_i [C, hidden], N/2
  /// zero rows. Computes taps [i0, i1) (threads split the taps).
  void tap_products(const MatRef& padded, Mat& g, std::int64_t i0, std::int64_t i1) const {
    const std::int64_t r = padded.rows(), r2 = r + c_.window - 1, hid = c_.hidden;
    for (std::int64_t i = i0; i < i1; ++i) {
      g.middleRows(i * r2, half_).setZero();
      g.middleRows(i * r2 + half_, r).noalias() = padded * w1_.middleCols(i * hid, hid);
      g.middleRows(i * r2 + half_ + r, half_).setZero();
    }
  }

  /// Step 2: running sums of the tap products along every diagonal d (d_idx = d + N/2 in [d0, d1)):
  /// pre[d_idx * N + m] = sum_{i <= m} G_i[d + i], suf[d_idx * N + m] = sum_{i >= m} G_i[d + i] (rows of
  /// `hidden` floats; pre, suf [R * N, hidden]). Output frame j of window t is the sum over the taps that stay
  /// inside the window, which is pre[(t + j) N + N - 1 + N/2 - j] for j >= N/2 and suf[(t + j) N + N/2 - j]
  /// for j < N/2: a copy per frame instead of ~N additions.
  void diagonal_sums(const Mat& g, Mat& pre, Mat& suf, std::int64_t d0, std::int64_t d1) const {
    const std::int64_t n = c_.window, hid = c_.hidden, r2 = g.rows() / n;
    for (std::int64_t d = d0; d < d1; ++d) {
      float* __restrict p = pre.data() + d * n * hid;
      float* __restrict q = suf.data() + d * n * hid;
      for (std::int64_t o = 0; o < hid; ++o) p[o] = g.data()[d * hid + o];
      for (std::int64_t i = 1; i < n; ++i) {
        const float* __restrict gi = g.data() + (i * (r2 + 1) + d) * hid;
        for (std::int64_t o = 0; o < hid; ++o) p[i * hid + o] = p[(i - 1) * hid + o] + gi[o];
      }
      const float* __restrict gl = g.data() + ((n - 1) * (r2 + 1) + d) * hid;
      for (std::int64_t o = 0; o < hid; ++o) q[(n - 1) * hid + o] = gl[o];
      for (std::int64_t i = n - 2; i >= 0; --i) {
        const float* __restrict gi = g.data() + (i * (r2 + 1) + d) * hid;
        for (std::int64_t o = 0; o < hid; ++o) q[i * hid + o] = q[(i + 1) * hid + o] + gi[o];
      }
    }
  }

  /// (A, F, S, B) of the K channels of window t (frames t - N/2 .. t + N/2 of the clip) from the diagonal sums.
  /// Each output points at K floats.
  void window_params(const Mat& pre, const Mat& suf, std::int64_t t, float* amp, float* freq, float* shift,
                     float* offset, WindowScratch& s) const {
    const std::int64_t n = c_.window, hid = c_.hidden, k = c_.channels;
    // Conv 1.
    s.e.resize(n, hid);
    for (std::int64_t j = 0; j < n; ++j) {
      const float* src = j >= half_ ? pre.data() + ((t + j) * n + n - 1 + half_ - j) * hid
                                    : suf.data() + ((t + j) * n + half_ - j) * hid;
      s.e.row(j) = Eigen::Map<const RowVec>(src, hid) + b1_;
    }
    // LayerNorm over the window's frames (per channel; weight and bias per frame; norm "layer"), then ELU.
    if (c_.layer_norm) {
      s.mean.resize(1, hid);
      s.inv.resize(1, hid);
      const float inv_n = 1.0f / static_cast<float>(n);
      s.mean = s.e.colwise().sum() * inv_n;
      s.e.rowwise() -= s.mean;
      s.inv = (s.e.array().square().colwise().sum() * inv_n + 1e-5f).rsqrt().matrix();
      s.e.array().rowwise() *= s.inv.array();
      s.e.array().colwise() *= g1_.array();
      s.e.array().colwise() += be1_.array();
    }
    nn::elu_(s.e);
    // Conv 2 (hidden -> K) on the window's own activations, zero padding inside the window:
    // h = W2 [N * K, hidden] * e^T, l[q, j] = b2[q] + sum_i h[i * K + q, j + i - N/2] over the valid taps.
    s.h.resize(n * k, n);
    s.h.noalias() = w2_ * s.e.transpose();
    s.l.resize(k, n);
    s.l.colwise() = b2_;
    for (std::int64_t i = 0; i < n; ++i) {
      const std::int64_t lo = std::max<std::int64_t>(0, half_ - i), hi = std::min<std::int64_t>(n - 1, n - 1 + half_ - i);
      for (std::int64_t q = 0; q < k; ++q)
        s.l.row(q).segment(lo, hi - lo + 1) += s.h.row(i * k + q).segment(lo + i - half_, hi - lo + 1);
    }
    params_of_latent(s.l, amp, freq, shift, offset);
  }

  /// FFT parameterisation of latent curves l [K, N] (models.PeriodicAutoencoder.parameters_of): exact DFT bins
  /// 0..N/2 (float products, double power sums), A = 2 sqrt(sum power) / N, F = power-weighted mean bin
  /// frequency, B = Re(c_0) / N, S = atan2(v1, v0) / 2 pi with v = phase_fc[k](l_k).
  void params_of_latent(const Mat& l, float* amp, float* freq, float* shift, float* offset) const {
    const std::int64_t n = c_.window, nb = n / 2 + 1;
    for (std::int64_t q = 0; q < c_.channels; ++q) {
      const auto x = l.row(q);
      double total = 0, wsum = 0;
      for (std::int64_t m = 1; m < nb; ++m) {
        const double re = x.dot(cos_.row(m)), im = x.dot(sin_.row(m));
        const double p = re * re + im * im;
        total += p;
        wsum += freqs_[m] * p;
      }
      const double v0 = fc_b_[q][0] + x.cast<double>().dot(fc_w_[q].row(0));
      const double v1 = fc_b_[q][1] + x.cast<double>().dot(fc_w_[q].row(1));
      amp[q] = static_cast<float>(2.0 * std::sqrt(total) / static_cast<double>(n));
      freq[q] = static_cast<float>(wsum / std::max(total, 1e-12));
      offset[q] = static_cast<float>(static_cast<double>(x.sum()) / static_cast<double>(n));
      shift[q] = static_cast<float>(std::atan2(v1, v0) / (2.0 * M_PI));
    }
  }

  /// PAE decoder (models.PeriodicAutoencoder.decode) for one set of parameters (K values each):
  /// curves [N, K] = A sin(2 pi (F t + S)) + B over the window time t = linspace(-s/2, s/2, N), and the
  /// reconstructed input window y [N, C] (time rows).
  void decode(const float* amp, const float* freq, const float* shift, const float* offset, Mat& y, Mat& curves,
              DecodeScratch& s) const {
    const std::int64_t n = c_.window, k = c_.channels;
    curves.resize(n, k);
    for (std::int64_t j = 0; j < n; ++j)
      for (std::int64_t q = 0; q < k; ++q)
        curves(j, q) = static_cast<float>(
            amp[q] * std::sin(2.0 * M_PI * (static_cast<double>(freq[q]) * args_[j] + shift[q])) + offset[q]);
    dec_conv1_.forward(curves, s.h, s.c1);
    for (std::int64_t o = 0; o < s.h.cols(); ++o) {  // LayerNorm over time per channel (norm "layer"), then ELU
      auto col = s.h.col(o).array();
      if (c_.layer_norm) {
        const float mean = col.mean();
        const float var = (col - mean).square().mean();
        col = (col - mean) * (1.0f / std::sqrt(var + 1e-5f)) * dec_g1_.array() + dec_b1_.array();
      }
      col = (col > 0.0f).select(col, col.expm1());
    }
    dec_conv2_.forward(s.h, y, s.c2);
  }

  const PaeConfig& config() const { return c_; }

 private:
  PaeConfig c_;
  std::int64_t half_ = 0;
  Mat w1_, w2_;                // [C, N * hidden], [N * K, hidden]
  RowVec b1_;
  Vec b2_;
  Vec g1_, be1_;               // enc_norm1 [N]
  std::vector<Eigen::MatrixXd> fc_w_;  // [2, N] per channel
  std::vector<Eigen::VectorXd> fc_b_;
  nn::Conv1d dec_conv1_, dec_conv2_;
  Vec dec_g1_, dec_b1_;
  Mat cos_, sin_;              // DFT tables [N/2 + 1, N]
  std::vector<double> freqs_, args_;
};

/// The five body parts' PAEs (phase.PhaseExtractor). Tensors: parts.<part>.* for every part of
/// phase_parts(). Immutable after construction (shareable across threads).
class PhaseExtractor {
 public:
  /// Buffers of extract(): padded part input [T + N - 1, C], tap products and their diagonal sums (shared; about
  /// 2 (T + N) N hidden floats), one WindowScratch per OpenMP thread.
  /// No allocation after the first call with the same number of frames and threads.
  struct Workspace {
    /// Per body part: padded input [T + N - 1, C_p], tap products, their diagonal sums.
    std::vector<Mat> padded, g, pre, suf;
    std::vector<PeriodicAutoencoder::WindowScratch> threads;
    PeriodicAutoencoder::DecodeScratch dec;
  };

  PhaseExtractor() = default;
  PhaseExtractor(const Config& cfg, WeightMap w) : PhaseExtractor(PhaseExtractorConfig::from(cfg), std::move(w)) {}
  PhaseExtractor(const PhaseExtractorConfig& c, WeightMap w) : c_(c) {
    const auto& names = phase_parts();
    for (size_t p = 0; p < names.size(); ++p) {
      paes_.emplace_back(c.pae[p], w.scope("parts." + names[p] + "."));
      const auto cin = static_cast<std::int64_t>(c.part_features[p].size());
      for (auto i : c.part_features[p]) max_feature_ = std::max(max_feature_, i);
      max_cin_ = std::max<std::int64_t>(max_cin_, cin);
      if (!c.root_relative.empty()) {
        ref_scale_.push_back(w.take_vec("ref_scale_" + names[p], cin));
        ref_offset_.push_back(w.take_vec("ref_offset_" + names[p], cin));
      }
    }
    for (auto i : c.root_relative) max_feature_ = std::max(max_feature_, i);
    detail::check_scope_used(w, "PhaseExtractor");
  }

  /// Per-frame phase parameters of normalised features [T, nfeats] (T >= 1): A, F, S, B [T, 5 K] in `out`
  /// (column part * K + k, parts in phase_parts() order).
  void extract(const MatRef& features, phase::PhaseParams& out, Workspace& ws) const {
    const std::int64_t t_len = features.rows();
    BPC_CHECK(t_len >= 1, "PhaseExtractor: empty motion (0 frames)");
    BPC_CHECK(features.cols() > max_feature_, "PhaseExtractor: features have ", features.cols(),
              " columns, the body parts use feature ", max_feature_);
    const int k = static_cast<int>(channels()), np = static_cast<int>(paes_.size());
    out.n_parts = np;
    out.n_channels = k;
    for (Mat* m : {&out.A, &out.F, &out.S, &out.B}) m->resize(t_len, np * k);
#ifdef _OPENMP
    const size_t nt = static_cast<size_t>(std::max(1, omp_get_max_threads()));
#else
    const size_t nt = 1;
#endif
    if (ws.threads.size() < nt) ws.threads.resize(nt);
    const std::int64_t n = window(), half = n / 2, rows = t_len + n - 1;
    for (auto* v : {&ws.padded, &ws.g, &ws.pre, &ws.suf})
      if (static_cast<int>(v->size()) != np) v->resize(static_cast<size_t>(np));
    for (int p = 0; p < np; ++p) {
      const auto& idx = c_.part_features[p];
      const std::int64_t cin = static_cast<std::int64_t>(idx.size()), hid = paes_[p].config().hidden;
      Mat& pad = ws.padded[p];
      pad.resize(rows, cin);
      for (std::int64_t r = 0; r < rows; ++r) {
        const std::int64_t src = std::clamp<std::int64_t>(r - half, 0, t_len - 1);
        for (std::int64_t c = 0; c < cin; ++c) pad(r, c) = features(src, idx[c]);
        if (!c_.root_relative.empty())  // the joint's velocity relative to the root's (PhaseExtractorConfig)
          for (std::int64_t c = 0; c < cin; ++c)
            pad(r, c) = pad(r, c) - ref_scale_[p](c) * features(src, c_.root_relative[c % 3]) + ref_offset_[p](c);
      }
      ws.g[p].resize(n * (rows + n - 1), hid);
      ws.pre[p].resize(rows * n, hid);
      ws.suf[p].resize(rows * n, hid);
    }
    // One parallel region for all parts, three work-shared loops (two barriers): tap products of every
    // (part, tap), diagonal sums of every (part, block of 8 diagonals), then every (part, window). Each item
    // is computed the same way whatever the thread count. Inside, Eigen's products are single-threaded
    // (stack buffers, no allocation, no nested threads).
    const std::int64_t n_diag = (rows + 7) / 8;
#pragma omp parallel
    {
#pragma omp for schedule(dynamic, 4)
      for (std::int64_t it = 0; it < np * n; ++it) {
        const int p = static_cast<int>(it / n);
        const std::int64_t i = it % n;
        paes_[p].tap_products(ws.padded[p], ws.g[p], i, i + 1);
      }
#pragma omp for schedule(dynamic, 4)
      for (std::int64_t it = 0; it < np * n_diag; ++it) {
        const int p = static_cast<int>(it / n_diag);
        const std::int64_t d = (it % n_diag) * 8;
        paes_[p].diagonal_sums(ws.g[p], ws.pre[p], ws.suf[p], d, std::min(rows, d + 8));
      }
#pragma omp for schedule(dynamic, 16)
      for (std::int64_t it = 0; it < np * t_len; ++it) {
        const int p = static_cast<int>(it / t_len);
        const std::int64_t t = it % t_len, col = static_cast<std::int64_t>(p) * k;
#ifdef _OPENMP
        PeriodicAutoencoder::WindowScratch& s = ws.threads[static_cast<size_t>(omp_get_thread_num())];
#else
        PeriodicAutoencoder::WindowScratch& s = ws.threads[0];
#endif
        paes_[p].window_params(ws.pre[p], ws.suf[p], t, out.A.data() + t * out.A.cols() + col,
                               out.F.data() + t * out.F.cols() + col, out.S.data() + t * out.S.cols() + col,
                               out.B.data() + t * out.B.cols() + col, s);
      }
    }
  }

  /// PAE decoder of part `part` (phase_parts() index) at frame `frame` of `params`: the reconstructed velocity
  /// window y [N, C_part] and the rebuilt latent curves [N, K].
  void decode(int part, const phase::PhaseParams& params, int frame, Mat& y, Mat& curves, Workspace& ws) const {
    BPC_CHECK(part >= 0 && part < static_cast<int>(paes_.size()), "PhaseExtractor::decode: part ", part,
              " outside [0, ", paes_.size(), ")");
    params.validate();
    BPC_CHECK(params.n_channels == channels() && params.n_parts == static_cast<int>(paes_.size()),
              "PhaseExtractor::decode: parameters have ", params.n_parts, " parts x ", params.n_channels,
              " channels, the model ", paes_.size(), " x ", channels());
    BPC_CHECK(frame >= 0 && frame < params.n_frames(), "PhaseExtractor::decode: frame ", frame, " outside [0, ",
              params.n_frames(), ")");
    const std::int64_t at = static_cast<std::int64_t>(frame) * params.A.cols() + part * params.n_channels;
    paes_[part].decode(params.A.data() + at, params.F.data() + at, params.S.data() + at, params.B.data() + at, y,
                       curves, ws.dec);
  }

  int channels() const { return static_cast<int>(c_.pae[0].channels); }
  std::int64_t window() const { return c_.pae[0].window; }
  bool with_offset() const { return c_.with_offset; }
  const PhaseExtractorConfig& config() const { return c_; }
  const PeriodicAutoencoder& part(int p) const { return paes_.at(static_cast<size_t>(p)); }

 private:
  PhaseExtractorConfig c_;
  std::vector<PeriodicAutoencoder> paes_;
  std::vector<Vec> ref_scale_, ref_offset_;  ///< per part, root-relative input only (empty otherwise)
  std::int64_t max_feature_ = 0, max_cin_ = 0;
};

}  // namespace bpc::model
