// bpc/model/denoiser.hpp - the latent denoiser (bpc_ref.models.Denoiser, MotionLCM V2 layout) and its
// head-less variant, the ControlNet trunk.
#pragma once

#include <optional>
#include <vector>

#include "bpc/core/config.hpp"
#include "bpc/core/tensor.hpp"
#include "bpc/core/weights.hpp"
#include "bpc/model/model_config.hpp"
#include "bpc/nn/activations.hpp"
#include "bpc/nn/linear.hpp"
#include "bpc/nn/transformer.hpp"

namespace bpc::model {

/// Denoiser: tokens [latent_pre(z) (n rows); time token; text token] + positions [query_pos[0..n-1];
/// query_pos[n_latent]; query_pos[n_latent + 1]] -> skip transformer encoder -> latent_post of the first n
/// tokens. z has n <= n_latent rows (fewer: a shorter clip of a time-invariant VAE, whose token count follows
/// the length; the time and text tokens keep their positions). The time token is
/// time_linear_2(silu(time_linear_1(sinusoid(t, time_dim) [+ cond_proj(guidance_embedding(w))]))).
/// Tensors: latent_pre, time_linear_1, time_linear_2, cond_proj (no bias; only when guidance_dim > 0),
/// text_proj, query_pos [n_latent + 2, d], transformer.*, latent_post (with_head only; with_head also
/// means the transformer's final norm).
///
/// Immutable after construction; one Workspace per thread (no allocation after the first call).
class Denoiser {
 public:
  struct Workspace {
    nn::SkipTransformer::Scratch st;
    Mat x;                    ///< tokens [B (n + 2), d]
    Mat lat;                  ///< [n, d]
    Mat heads;                ///< [B n, d] the latent rows of a batch of B > 1 sequences
    Mat temb, gemb, tc, t1, t2;  ///< time-token pipeline [1, *]
    Mat text;                 ///< [B, d] projected text rows
  };

  Denoiser() = default;
  /// `with_head` false builds the ControlNet trunk (no final norm, no latent_post).
  Denoiser(const Config& cfg, WeightMap w, bool with_head = true)
      : Denoiser(DenoiserConfig::from(cfg), std::move(w), with_head) {}
  Denoiser(const DenoiserConfig& c, WeightMap w, bool with_head = true) : c_(c), with_head_(with_head) {
    const std::int64_t d = c.d_model;
    latent_pre_ = nn::Linear(w.scope("latent_pre."), c.latent_dim, d);
    time_linear_1_ = nn::Linear(w.scope("time_linear_1."), c.time_dim, d);
    time_linear_2_ = nn::Linear(w.scope("time_linear_2."), d, d);
    if (c.guidance_dim > 0) cond_proj_ = nn::Linear(w.scope("cond_proj."), c.guidance_dim, c.time_dim, false);
    text_proj_ = nn::Linear(w.scope("text_proj."), c.text_dim, d);
    query_pos_ = w.take_mat("query_pos", c.n_latent + 2, d);
    transformer_ = nn::SkipTransformer(w.scope("transformer."), {d, c.n_heads, c.ff_size, c.n_layers, false, with_head});
    if (with_head) latent_post_ = nn::Linear(w.scope("latent_post."), d, c.latent_dim);
    if (with_head) detail::check_scope_used(w, "Denoiser");  // the trunk lives inside a ControlNet's file
  }

  /// Prediction (epsilon or velocity) out [n, latent_dim] for z [n, latent_dim] (1 <= n <= n_latent) at time-step
  /// value `timestep` (DDPM step 0..999, or 1000 t for flow), text_emb [1, text_dim] (zeros = unconditional).
  /// `guidance`: the LCM guidance scale w, required when guidance_dim > 0 (ignored otherwise, as in Python).
  /// `residuals`: nullable; n_layers ControlNet residuals [n + 2, d] added to the block outputs.
  ///
  /// Batch of texts: text_emb [B, text_dim] runs B sequences (same z, time and guidance, text row b) in one pass
  /// (e.g. the classifier-free-guidance pair: conditional and zero embedding): out [B n, latent_dim] holds
  /// sequence b's prediction in rows [b n, (b + 1) n), residuals are [B (n + 2), d] (sequence b's rows at
  /// b (n + 2)). Each sequence gives what a call with its text row alone gives (Models.DenoiserBatchOfTexts).
  void forward(const MatRef& z, double timestep, const MatRef& text_emb, std::optional<double> guidance,
               const std::vector<Mat>* residuals, Mat& out, Workspace& ws) const {
    BPC_CHECK(with_head_, "Denoiser::forward: this is a head-less ControlNet trunk; use trunk()");
    // A few dozen tokens: the large products split their output columns between the threads, the small ones
    // stay on this thread (nn/gemm.hpp).
    const Eigen::Index n = z.rows(), B = tokens(z, timestep, text_emb, guidance, ws);
    transformer_.forward_(ws.x, nullptr, nullptr, nullptr, residuals, nullptr, ws.st, B > 1 ? n + 2 : 0);
    if (B == 1) {
      latent_post_.forward(ws.x.topRows(n), out);
      return;
    }
    ws.heads.resize(B * n, c_.d_model);
    for (Eigen::Index b = 0; b < B; ++b) ws.heads.middleRows(b * n, n) = ws.x.middleRows(b * (n + 2), n);
    latent_post_.forward(ws.heads, out);
  }

  /// The transformer's n_layers block outputs [B (n + 2), d] (ControlNet trunk; the final norm, when
  /// there is one, is not part of the blocks); text_emb [B, text_dim] as for forward.
  void trunk(const MatRef& z, double timestep, const MatRef& text_emb, std::optional<double> guidance,
             std::vector<Mat>& blocks, Workspace& ws) const {
    const Eigen::Index n = z.rows(), B = tokens(z, timestep, text_emb, guidance, ws);
    transformer_.forward_(ws.x, nullptr, nullptr, nullptr, nullptr, &blocks, ws.st, B > 1 ? n + 2 : 0);
  }

  /// The input tokens into ws.x [B (n + 2), d], n = z.rows(), B = text_emb.rows() (models.Denoiser.tokens,
  /// once per text row); returns B.
  Eigen::Index tokens(const MatRef& z, double timestep, const MatRef& text_emb, std::optional<double> guidance,
                      Workspace& ws) const {
    BPC_CHECK(z.rows() >= 1 && z.rows() <= c_.n_latent, "Denoiser: ", z.rows(),
              " latent tokens, the model takes 1 to ", c_.n_latent);
    detail::check_shape(z, z.rows(), c_.latent_dim, "Denoiser", "z");
    BPC_CHECK(text_emb.rows() >= 1, "Denoiser: the text embedding has no rows");
    detail::check_shape(text_emb, text_emb.rows(), c_.text_dim, "Denoiser", "text embedding");
    detail::timestep_sinusoid_into(ws.temb, timestep, c_.time_dim);
    if (c_.guidance_dim > 0) {
      BPC_CHECK(guidance.has_value(), "Denoiser: this denoiser embeds the guidance scale (guidance_dim ",
                c_.guidance_dim, "): pass guidance");
      detail::guidance_embedding_into(ws.gemb, *guidance, c_.guidance_dim);
      cond_proj_.forward(ws.gemb, ws.tc);
      ws.temb += ws.tc;
    }
    time_linear_1_.forward(ws.temb, ws.t1);
    nn::silu_(ws.t1);
    time_linear_2_.forward(ws.t1, ws.t2);
    text_proj_.forward(text_emb, ws.text);
    latent_pre_.forward(z, ws.lat);
    const std::int64_t n = z.rows(), nmax = c_.n_latent, B = text_emb.rows();
    ws.x.resize(B * (n + 2), c_.d_model);
    for (std::int64_t b = 0; b < B; ++b) {
      const std::int64_t r = b * (n + 2);
      ws.x.middleRows(r, n) = ws.lat + query_pos_.topRows(n);
      ws.x.row(r + n) = ws.t2 + query_pos_.row(nmax);
      ws.x.row(r + n + 1) = ws.text.row(b) + query_pos_.row(nmax + 1);
    }
    return B;
  }

  const DenoiserConfig& config() const { return c_; }
  bool with_head() const { return with_head_; }

 private:
  DenoiserConfig c_;
  bool with_head_ = true;
  nn::Linear latent_pre_, time_linear_1_, time_linear_2_, cond_proj_, text_proj_, latent_post_;
  Mat query_pos_;
  nn::SkipTransformer transformer_;
};

}  // namespace bpc::model
