// bpc/model/phase_encoder.hpp - the phase encoder of the Phase ControlNet (bpc_ref.models.PhaseEncoder):
// phase manifold P [T, phase_dim] -> g [n, latent_dim] (n = tokens_for(T): n_latent unless frames_per_token).
#pragma once

#include <string>
#include <vector>

#include "bpc/core/config.hpp"
#include "bpc/core/tensor.hpp"
#include "bpc/core/weights.hpp"
#include "bpc/model/model_config.hpp"
#include "bpc/nn/activations.hpp"
#include "bpc/nn/conv1d.hpp"
#include "bpc/nn/linear.hpp"

namespace bpc::model {

/// torch.nn.functional.adaptive_avg_pool1d over time: x [T, C] -> y [n, C], row i = mean of rows
/// [floor(i T / n), ceil((i + 1) T / n)) (bins overlap when T is not a multiple of n, repeat when T < n).
inline void adaptive_avg_pool_rows(const MatRef& x, std::int64_t n, Mat& y) {
  const std::int64_t t = x.rows();
  BPC_CHECK(t >= 1 && n >= 1, "adaptive_avg_pool: ", t, " rows into ", n, " bins");
  y.resize(n, x.cols());
  for (std::int64_t i = 0; i < n; ++i) {
    const std::int64_t a = (i * t) / n, b = ((i + 1) * t + n - 1) / n;
    y.row(i) = x.middleRows(a, b - a).colwise().sum() / static_cast<float>(b - a);
  }
}

/// Conv1d stack (kernel k, padding k / 2, SiLU after each), adaptive average pooling into one bin per latent
/// token (tokens_for(T): n_latent, or ceil(T / frames_per_token) with the VAE's time-invariant layout),
/// projection `proj`. Tensors: convs.{i}.weight [c_{i+1}, c_i, k], convs.{i}.bias, proj.
/// At batch size 1 Python's re-masking after each conv is the convolution's zero padding, so no mask here.
class PhaseEncoder {
 public:
  struct Workspace {
    std::vector<nn::Conv1d::Scratch> conv;  ///< one im2col buffer per conv (their widths differ)
    std::vector<Mat> h;  ///< output of conv i [T, channels[i]]
    Mat pooled;  ///< [n, c_last]
  };

  PhaseEncoder() = default;
  PhaseEncoder(const Config& cfg, WeightMap w) : PhaseEncoder(PhaseEncoderConfig::from(cfg), std::move(w)) {}
  PhaseEncoder(const PhaseEncoderConfig& c, WeightMap w) : c_(c) {
    std::int64_t in = c.phase_dim;
    for (size_t i = 0; i < c.channels.size(); ++i) {
      convs_.emplace_back(w.scope("convs." + std::to_string(i) + "."), in, c.channels[i], c.kernel, 1, c.kernel / 2);
      in = c.channels[i];
    }
    proj_ = nn::Linear(w.scope("proj."), in, c.latent_dim);
  }

  /// Pooling bins (= latent tokens) for a phase of n_frames.
  std::int64_t tokens_for(std::int64_t n_frames) const { return c_.tokens_for(n_frames); }

  /// phase [T, phase_dim] (T >= 1) -> g [tokens_for(T), latent_dim].
  void forward(const MatRef& phase, Mat& g, Workspace& ws) const {
    BPC_CHECK(phase.cols() == c_.phase_dim, "PhaseEncoder: phase has ", phase.cols(), " columns, the model takes ",
              c_.phase_dim);
    BPC_CHECK(phase.rows() >= 1, "PhaseEncoder: empty phase (0 frames)");
    if (ws.h.size() != convs_.size()) ws.h.resize(convs_.size());
    if (ws.conv.size() != convs_.size()) ws.conv.resize(convs_.size());
    for (size_t i = 0; i < convs_.size(); ++i) {
      if (i == 0) convs_[0].forward(phase, ws.h[0], ws.conv[0]);
      else convs_[i].forward(ws.h[i - 1], ws.h[i], ws.conv[i]);
      nn::silu_(ws.h[i]);
    }
    adaptive_avg_pool_rows(ws.h.back(), tokens_for(phase.rows()), ws.pooled);
    proj_.forward(ws.pooled, g);
  }

  const PhaseEncoderConfig& config() const { return c_; }

 private:
  PhaseEncoderConfig c_;
  std::vector<nn::Conv1d> convs_;
  nn::Linear proj_;
};

}  // namespace bpc::model
