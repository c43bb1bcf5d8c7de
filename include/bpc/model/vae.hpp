// bpc/model/vae.hpp - the MLD-style motion VAE (bpc_ref.models.MotionVAE) at batch size 1.
#pragma once

#include <string>

#include "bpc/core/config.hpp"
#include "bpc/core/tensor.hpp"
#include "bpc/core/weights.hpp"
#include "bpc/model/model_config.hpp"
#include "bpc/nn/linear.hpp"
#include "bpc/nn/transformer.hpp"

namespace bpc::model {

/// Motion VAE: encoder (distribution tokens + frames -> skip transformer encoder -> mu, logvar tokens) and
/// decoder (learned frame queries cross-attending to the latent tokens -> features).
///
/// Tensors (names as models.MotionVAE): skel_embedding, global_motion_token [2n, d], query_pos_encoder
/// [max_frames + 2n, d], encoder.*, latent_proj, decoder_latent_proj, mem_pos [n, d], query_pos_decoder
/// [max_frames, d], decoder.*, final_layer, and the latent statistics latent_mean / latent_std
/// [n_latent, latent_dim] that export.py stores in vae.npz.
///
/// Immutable after construction (share one across threads); each thread passes its own Workspace, which
/// allocates nothing after the first call with the same shapes.
class MotionVAE {
 public:
  /// Buffers of one direction; encode and decode keep their own, so alternating them does not reallocate.
  struct Buffers {
    nn::SkipTransformer::Scratch st;
    Mat tokens;  ///< encoder tokens [2n + T, d] / decoder queries [T, d]
    Mat h;       ///< [T, d]
    Mat dist;    ///< [2n, latent_dim]
    Mat mem;     ///< decoder memory [n, d]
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

  /// features [T, nfeats] (normalised, 1 <= T <= max_frames) -> mu, logvar [n_latent, latent_dim].
  void encode(const MatRef& features, Mat& mu, Mat& logvar, Workspace& wsp) const {
    Buffers& ws = wsp.enc;
    const std::int64_t t = features.rows(), n = c_.n_latent;
    BPC_CHECK(features.cols() == c_.nfeats, "MotionVAE::encode: features have ", features.cols(),
              " columns, the model takes ", c_.nfeats);
    BPC_CHECK(t >= 1 && t <= c_.max_frames, "MotionVAE::encode: ", t, " frames, the model takes 1 to ",
              c_.max_frames);
    skel_embedding_.forward(features, ws.h);
    ws.tokens.resize(2 * n + t, c_.d_model);
    ws.tokens.topRows(2 * n) = global_motion_token_;
    ws.tokens.bottomRows(t) = ws.h;
    ws.tokens += query_pos_encoder_.topRows(2 * n + t);
    encoder_.forward_(ws.tokens, nullptr, nullptr, nullptr, nullptr, nullptr, ws.st);
    latent_proj_.forward(ws.tokens.topRows(2 * n), ws.dist);
    mu = ws.dist.topRows(n);
    logvar = ws.dist.bottomRows(n);
  }

  /// z [n_latent, latent_dim] (un-normalised: z * latent_std + latent_mean) -> features [n_frames, nfeats].
  void decode(const MatRef& z, std::int64_t n_frames, Mat& features, Workspace& wsp) const {
    Buffers& ws = wsp.dec;
    detail::check_shape(z, c_.n_latent, c_.latent_dim, "MotionVAE::decode", "z");
    BPC_CHECK(n_frames >= 1 && n_frames <= c_.max_frames, "MotionVAE::decode: n_frames ", n_frames,
              " is outside [1, ", c_.max_frames, "] (the model's max_frames)");
    nn::serial([&] {
      decoder_latent_proj_.forward(z, ws.mem);
      ws.mem += mem_pos_;
    });
    ws.tokens.resize(n_frames, c_.d_model);
    ws.tokens = query_pos_decoder_.topRows(n_frames);  // zero queries + positions
    decoder_.forward_(ws.tokens, &ws.mem, nullptr, nullptr, nullptr, nullptr, ws.st);  // row-parallel
    nn::serial([&] { final_layer_.forward(ws.tokens, features); });
  }

  /// z <- z * latent_std + latent_mean (the pipeline's un-normalisation before decode), in place.
  void denormalise_latent_(Mat& z) const {
    detail::check_shape(z, c_.n_latent, c_.latent_dim, "MotionVAE::denormalise_latent_", "z");
    z.array() = z.array() * latent_std_.array() + latent_mean_.array();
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
