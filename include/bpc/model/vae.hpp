// bpc/model/vae.hpp - the MLD-style motion VAE (bpc_ref.models.MotionVAE) at batch size 1.
#pragma once

#include <algorithm>
#include <cmath>
#include <string>

#include "bpc/core/config.hpp"
#include "bpc/core/tensor.hpp"
#include "bpc/core/weights.hpp"
#include "bpc/model/model_config.hpp"
#include "bpc/nn/linear.hpp"
#include "bpc/nn/transformer.hpp"

namespace bpc::model {

/// The time-aligned latent layout's interpolation matrix, written into `w` as [n_frames, n_latent]: token i
/// sits at frame (i + 0.5) * s - 0.5 with s = n_frames / n_latent (the centres of n_latent equal segments) or
/// s = frames_per_token when that is > 0 (fixed-duration tokens); each frame linearly interpolates its two
/// nearest tokens (clamped at the ends), rows sum to 1. With pooling = true it writes the transpose with rows
/// normalised to sum 1 ([n_latent, n_frames], the encoder's window average). Twin of
/// bpc_ref.models.time_alignment / time_pooling; computed in double like the reference.
inline void time_alignment(std::int64_t n_frames, std::int64_t n_latent, bool pooling, Mat& w,
                           std::int64_t frames_per_token = 0) {
  if (pooling) {
    w.setZero(n_latent, n_frames);
  } else {
    w.setZero(n_frames, n_latent);
  }
  const double s = frames_per_token > 0 ? static_cast<double>(frames_per_token)
                                        : static_cast<double>(n_frames) / static_cast<double>(n_latent);
  for (std::int64_t t = 0; t < n_frames; ++t) {
    double u = (static_cast<double>(t) + 0.5) / s - 0.5;
    u = std::min(std::max(u, 0.0), static_cast<double>(n_latent - 1));
    const auto i0 = static_cast<std::int64_t>(std::floor(u));
    const std::int64_t i1 = std::min<std::int64_t>(i0 + 1, n_latent - 1);
    const double f = u - static_cast<double>(i0);
    (pooling ? w(i0, t) : w(t, i0)) += static_cast<float>(1.0 - f);
    (pooling ? w(i1, t) : w(t, i1)) += static_cast<float>(f);
  }
  if (pooling) {
    for (std::int64_t i = 0; i < n_latent; ++i) {
      double sum = 0.0;
      for (std::int64_t t = 0; t < n_frames; ++t) sum += w(i, t);
      w.row(i) *= static_cast<float>(1.0 / std::max(sum, 1e-12));
    }
  }
}

/// Motion VAE: encoder (distribution tokens + frames -> skip transformer encoder -> mu, logvar tokens) and
/// decoder (learned frame queries cross-attending to the latent tokens -> features).
///
/// Two latent layouts (config key `time_aligned`, default false): MLD's global tokens, or time-aligned
/// tokens, where distribution token i (mu and logvar) starts from the window average of segment i's frame
/// embeddings and each frame query starts from the interpolated latent memory at its time
/// (time_alignment). The tensors are the same in both.
///
/// frames_per_token > 0 (needs time_aligned) is the time-invariant layout: every token covers that many frames
/// and a clip of T frames has n = tokens_for(T) = ceil(T / frames_per_token) tokens (n_latent = the count at
/// max_frames). The clip's distribution tokens are rows 0..n-1 (mu) and n_latent..n_latent+n-1 (logvar) of
/// global_motion_token (with the same rows of query_pos_encoder), its frames take query_pos_encoder
/// [2 n_latent + t], its decoder memory is the first n rows of mem_pos. At batch size 1 nothing is masked: a
/// clip with n tokens runs n tokens. With frames_per_token 0, n = n_latent for every T (the layouts above).
///
/// Tensors (names as models.MotionVAE): skel_embedding, global_motion_token [2n, d], query_pos_encoder
/// [max_frames + 2n, d], encoder.*, latent_proj, decoder_latent_proj, mem_pos [n, d], query_pos_decoder
/// [max_frames, d], decoder.*, final_layer, and the latent statistics latent_mean / latent_std
/// [n_latent, latent_dim] that export.py stores in vae.npz (a clip of n tokens uses their first n rows).
///
/// Immutable after construction (share one across threads); each thread passes its own Workspace, which
/// allocates nothing after the first call with the same shapes.
class MotionVAE {
 public:
  /// Buffers of one direction; encode and decode keep their own, so alternating them does not reallocate.
  struct Buffers {
    nn::SkipTransformer::Scratch st;
    Mat tokens;  ///< encoder tokens [2n + T, d] / decoder queries [T, d] (n = tokens_for(T) <= n_latent)
    Mat h;       ///< [T, d]
    Mat dist;    ///< [2n, latent_dim]
    Mat mem;     ///< decoder memory [n, d]
    Mat align;   ///< time-aligned layout: pooling [n, T] (encoder) / interpolation [T, n] (decoder)
    Mat pooled;  ///< encoder: [n, d]
  };
  struct Workspace {
    Buffers enc, dec;
  };

  MotionVAE() = default;
  /// `cfg`: the component's config (VaeConfig keys); `w`: its tensors (e.g. WeightMap::load("vae.npz")).
  MotionVAE(const Config& cfg, WeightMap w) : MotionVAE(VaeConfig::from(cfg), std::move(w)) {}
  MotionVAE(const VaeConfig& c, WeightMap w) : c_(c) {
    const std::int64_t d = c.d_model, n = c.n_latent;
    skel_embedding_ = nn::Linear(w.scope("skel_embedding."), c.nfeats, d);
    global_motion_token_ = w.take_mat("global_motion_token", 2 * n, d);
    query_pos_encoder_ = w.take_mat("query_pos_encoder", c.max_frames + 2 * n, d);
    encoder_ = nn::SkipTransformer(w.scope("encoder."), c.transformer(false));
    latent_proj_ = nn::Linear(w.scope("latent_proj."), d, c.latent_dim);
    decoder_latent_proj_ = nn::Linear(w.scope("decoder_latent_proj."), c.latent_dim, d);
    mem_pos_ = w.take_mat("mem_pos", n, d);
    query_pos_decoder_ = w.take_mat("query_pos_decoder", c.max_frames, d);
    decoder_ = nn::SkipTransformer(w.scope("decoder."), c.transformer(true));
    final_layer_ = nn::Linear(w.scope("final_layer."), d, c.nfeats);
    latent_mean_ = w.take_mat("latent_mean", n, c.latent_dim);
    latent_std_ = w.take_mat("latent_std", n, c.latent_dim);
    detail::check_scope_used(w, "MotionVAE");
  }

  /// Latent tokens of a clip of n_frames (n_latent unless frames_per_token is set).
  std::int64_t tokens_for(std::int64_t n_frames) const { return c_.tokens_for(n_frames); }

  /// features [T, nfeats] (normalised, 1 <= T <= max_frames) -> mu, logvar [tokens_for(T), latent_dim].
  void encode(const MatRef& features, Mat& mu, Mat& logvar, Workspace& wsp) const {
    Buffers& ws = wsp.enc;
    const std::int64_t t = features.rows(), nmax = c_.n_latent;
    BPC_CHECK(features.cols() == c_.nfeats, "MotionVAE::encode: features have ", features.cols(),
              " columns, the model takes ", c_.nfeats);
    BPC_CHECK(t >= 1 && t <= c_.max_frames, "MotionVAE::encode: ", t, " frames, the model takes 1 to ",
              c_.max_frames);
    const std::int64_t n = tokens_for(t);
    skel_embedding_.forward(features, ws.h);
    ws.tokens.resize(2 * n + t, c_.d_model);
    ws.tokens.topRows(n) = global_motion_token_.topRows(n) + query_pos_encoder_.topRows(n);  // mu tokens
    ws.tokens.middleRows(n, n) =
        global_motion_token_.middleRows(nmax, n) + query_pos_encoder_.middleRows(nmax, n);  // logvar tokens
    ws.tokens.bottomRows(t) = ws.h + query_pos_encoder_.middleRows(2 * nmax, t);
    if (c_.time_aligned) {
      nn::serial([&] {
        time_alignment(t, n, /*pooling=*/true, ws.align, c_.frames_per_token);
        ws.pooled.noalias() = ws.align * ws.h;
        ws.tokens.topRows(n) += ws.pooled;         // mu tokens
        ws.tokens.middleRows(n, n) += ws.pooled;   // logvar tokens
      });
    }
    encoder_.forward_(ws.tokens, nullptr, nullptr, nullptr, nullptr, nullptr, ws.st);
    latent_proj_.forward(ws.tokens.topRows(2 * n), ws.dist);
    mu = ws.dist.topRows(n);
    logvar = ws.dist.bottomRows(n);
  }

  /// z [tokens_for(n_frames), latent_dim] (un-normalised: z * latent_std + latent_mean) -> features
  /// [n_frames, nfeats].
  void decode(const MatRef& z, std::int64_t n_frames, Mat& features, Workspace& wsp) const {
    Buffers& ws = wsp.dec;
    BPC_CHECK(n_frames >= 1 && n_frames <= c_.max_frames, "MotionVAE::decode: n_frames ", n_frames,
              " is outside [1, ", c_.max_frames, "] (the model's max_frames)");
    const std::int64_t n = tokens_for(n_frames);
    BPC_CHECK(z.rows() == n, "MotionVAE::decode: ", z.rows(), " latent tokens for ", n_frames, " frames, expected ", n,
              c_.frames_per_token > 0 ? " (ceil(n_frames / frames_per_token))" : " (n_latent)");
    detail::check_shape(z, n, c_.latent_dim, "MotionVAE::decode", "z");
    nn::serial([&] {
      decoder_latent_proj_.forward(z, ws.mem);
      ws.mem += mem_pos_.topRows(n);
    });
    ws.tokens.resize(n_frames, c_.d_model);
    ws.tokens = query_pos_decoder_.topRows(n_frames);  // zero queries + positions
    if (c_.time_aligned) {
      nn::serial([&] {
        time_alignment(n_frames, n, /*pooling=*/false, ws.align, c_.frames_per_token);
        ws.tokens.noalias() += ws.align * ws.mem;  // + the latent memory interpolated at each frame
      });
    }
    decoder_.forward_(ws.tokens, &ws.mem, nullptr, nullptr, nullptr, nullptr, ws.st);  // row-parallel
    nn::serial([&] { final_layer_.forward(ws.tokens, features); });
  }

  /// z <- z * latent_std + latent_mean (the pipeline's un-normalisation before decode), in place; z has
  /// n <= n_latent rows (a clip's token count) and takes the first n rows of the statistics.
  void denormalise_latent_(Mat& z) const {
    BPC_CHECK(z.rows() >= 1 && z.rows() <= c_.n_latent, "MotionVAE::denormalise_latent_: z has ", z.rows(),
              " tokens, the model has 1 to ", c_.n_latent);
    detail::check_shape(z, z.rows(), c_.latent_dim, "MotionVAE::denormalise_latent_", "z");
    const std::int64_t n = z.rows();
    z.array() = z.array() * latent_std_.topRows(n).array() + latent_mean_.topRows(n).array();
  }

  /// Latent statistics [n_latent, latent_dim].
  const Mat& latent_mean() const { return latent_mean_; }
  const Mat& latent_std() const { return latent_std_; }
  const VaeConfig& config() const { return c_; }

 private:
  VaeConfig c_;
  nn::Linear skel_embedding_, latent_proj_, decoder_latent_proj_, final_layer_;
  Mat global_motion_token_, mem_pos_, latent_mean_, latent_std_, query_pos_encoder_, query_pos_decoder_;
  nn::SkipTransformer encoder_, decoder_;
};

}  // namespace bpc::model
