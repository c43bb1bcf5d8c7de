// bpc/model/controlnet.hpp - the Phase ControlNet (bpc_ref.models.PhaseControlNet, paper eq. 7-8).
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "bpc/core/config.hpp"
#include "bpc/core/tensor.hpp"
#include "bpc/core/weights.hpp"
#include "bpc/model/denoiser.hpp"
#include "bpc/model/model_config.hpp"
#include "bpc/model/phase_encoder.hpp"
#include "bpc/nn/activations.hpp"
#include "bpc/nn/linear.hpp"
#include "bpc/nn/parallel.hpp"

namespace bpc::model {

/// Phase encoder + control MLP (cond_mlp_1..3, SiLU between) + a head-less copy of the denoiser trunk
/// (`controlnet.*`) + one projection per block (`controlnet_blocks.{l}`, zero-initialised in training).
///
/// Use: control = control_embedding(P) once per generation; then at every denoiser call
/// residuals(z, t, text, control, w, strength) -> r, and Denoiser::forward(..., &r, ...).
/// Immutable after construction; one Workspace per thread (no allocation after the first call).
class PhaseControlNet {
 public:
  struct Workspace {
    PhaseEncoder::Workspace pe;
    Mat g, h1, h2;             ///< control MLP [n, *] (n latent tokens)
    Denoiser::Workspace trunk;
    Mat zc;                    ///< z + control
    std::vector<Mat> blocks;   ///< trunk block outputs
  };

  PhaseControlNet() = default;
  PhaseControlNet(const Config& cfg, WeightMap w) : PhaseControlNet(ControlNetConfig::from(cfg), std::move(w)) {}
  PhaseControlNet(const ControlNetConfig& c, WeightMap w) : c_(c) {
    const std::int64_t ld = c.denoiser.latent_dim, hid = c.cond_hidden, d = c.denoiser.d_model;
    phase_encoder_ = PhaseEncoder(c.phase_encoder, w.scope("phase_encoder."));
    cond_mlp_1_ = nn::Linear(w.scope("cond_mlp_1."), ld, hid);
    cond_mlp_2_ = nn::Linear(w.scope("cond_mlp_2."), hid, hid);
    cond_mlp_3_ = nn::Linear(w.scope("cond_mlp_3."), hid, ld);
    trunk_ = Denoiser(c.denoiser, w.scope("controlnet."), /*with_head=*/false);
    for (std::int64_t l = 0; l < c.denoiser.n_layers; ++l)
      blocks_.emplace_back(w.scope("controlnet_blocks." + std::to_string(l) + "."), d, d);
    detail::check_scope_used(w, "PhaseControlNet");
  }

  /// MLP(phase_encoder(P)): phase [T, phase_dim] -> control [n, latent_dim], n = phase_encoder().tokens_for(T)
  /// (n_latent unless frames_per_token is set), added to z_t.
  void control_embedding(const MatRef& phase, Mat& control, Workspace& ws) const {
    nn::serial([&] {  // small products: single-threaded (nn/parallel.hpp)
      phase_encoder_.forward(phase, ws.g, ws.pe);
      cond_mlp_1_.forward(ws.g, ws.h1);
      nn::silu_(ws.h1);
      cond_mlp_2_.forward(ws.h1, ws.h2);
      nn::silu_(ws.h2);
      cond_mlp_3_.forward(ws.h2, control);
    });
  }

  /// The n_layers residuals strength * controlnet_blocks[l](block_l) [n + 2, d] of the trunk run on
  /// z + control (models.PhaseControlNet.forward); z and control [n, latent_dim], 1 <= n <= n_latent.
  /// `guidance` as for Denoiser::forward. text_emb [B, text_dim] with B > 1 runs B sequences in one pass
  /// (Denoiser::forward's batch of texts): residuals [B (n + 2), d], ready for that batched forward.
  void residuals(const MatRef& z, double timestep, const MatRef& text_emb, const MatRef& control,
                 std::optional<double> guidance, double strength, std::vector<Mat>& out, Workspace& ws) const {
    const auto& dc = c_.denoiser;
    BPC_CHECK(z.rows() >= 1 && z.rows() <= dc.n_latent, "PhaseControlNet: ", z.rows(),
              " latent tokens, the model takes 1 to ", dc.n_latent);
    detail::check_shape(z, z.rows(), dc.latent_dim, "PhaseControlNet", "z");
    detail::check_shape(control, z.rows(), dc.latent_dim, "PhaseControlNet", "control embedding");
    ws.zc.resize(z.rows(), dc.latent_dim);
    ws.zc = z + control;
    if (out.size() != blocks_.size()) out.resize(blocks_.size());
    // n + 2 tokens: threads as in Denoiser::forward.
    trunk_.trunk(ws.zc, timestep, text_emb, guidance, ws.blocks, ws.trunk);
    const float s = static_cast<float>(strength);
    for (size_t l = 0; l < blocks_.size(); ++l) {
      blocks_[l].forward(ws.blocks[l], out[l]);
      if (s != 1.0f) out[l] *= s;
    }
  }

  const ControlNetConfig& config() const { return c_; }
  const PhaseEncoder& phase_encoder() const { return phase_encoder_; }

 private:
  ControlNetConfig c_;
  PhaseEncoder phase_encoder_;
  nn::Linear cond_mlp_1_, cond_mlp_2_, cond_mlp_3_;
  Denoiser trunk_;
  std::vector<nn::Linear> blocks_;
};

}  // namespace bpc::model
