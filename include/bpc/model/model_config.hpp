// bpc/model/model_config.hpp - the size configs of bpc's model components (model.json:
// components.<name>.config), parsed with errors that name the missing or mistyped key, and the helpers every
// component shares (scope checks, in-place embeddings).
//
// Keys are exactly those of tools/bpc_ref/models.py / phase.py (the dicts exported by tools/bpc_ref/export.py).
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "bpc/core/config.hpp"
#include "bpc/core/error.hpp"
#include "bpc/core/tensor.hpp"
#include "bpc/core/weights.hpp"
#include "bpc/nn/transformer.hpp"

namespace bpc::model {

namespace detail {
inline std::int64_t positive(const Config& c, const std::string& key) {
  const std::int64_t v = c.at_int(key);
  BPC_CHECK(v > 0, c.where(), ".", key, ": must be positive, got ", v);
  return v;
}
inline std::int64_t odd_layers(const Config& c) {
  const std::int64_t v = positive(c, "n_layers");
  BPC_CHECK(v % 2 == 1, c.where(), ".n_layers: the skip transformer needs an odd number of layers, got ", v);
  return v;
}

/// Fails when a tensor under `w.prefix()` was never taken (a tensor the C++ component does not know).
inline void check_scope_used(const WeightMap& w, const std::string& what) {
  std::vector<std::string> bad;
  for (const auto& n : w.unused())
    if (n.compare(0, w.prefix().size(), w.prefix()) == 0) bad.push_back(n);
  if (bad.empty()) return;
  std::string list;
  for (size_t i = 0; i < bad.size() && i < 20; ++i) list += (i ? ", '" : "'") + bad[i] + "'";
  if (bad.size() > 20) list += ", ... (" + std::to_string(bad.size() - 20) + " more)";
  fail("weights '", w.label(), "': ", what, ": ", bad.size(), " unknown tensor(s) not used by the model: ", list);
}

/// nn::timestep_sinusoid written into `e` ([1, dim], no allocation once sized); same formula, in double.
inline void timestep_sinusoid_into(Mat& e, double t, std::int64_t dim) {
  e.resize(1, dim);
  e.setZero();
  const std::int64_t half = dim / 2;
  for (std::int64_t i = 0; i < half; ++i) {
    const double f = std::exp(-std::log(10000.0) * static_cast<double>(i) / static_cast<double>(half));
    e(0, i) = static_cast<float>(std::cos(t * f));  // flip_sin_to_cos: [cos, sin]
    e(0, half + i) = static_cast<float>(std::sin(t * f));
  }
}

/// nn::guidance_scale_embedding written into `e` ([1, dim]); same formula, in double.
inline void guidance_embedding_into(Mat& e, double w, std::int64_t dim) {
  const std::int64_t half = dim / 2;
  BPC_CHECK(half >= 2, "guidance_scale_embedding: dim ", dim, " is too small (need >= 4)");
  e.resize(1, dim);
  e.setZero();
  const double ws = w * 1000.0, scale = std::log(10000.0) / static_cast<double>(half - 1);
  for (std::int64_t i = 0; i < half; ++i) {
    const double a = ws * std::exp(-scale * static_cast<double>(i));
    e(0, i) = static_cast<float>(std::sin(a));
    e(0, half + i) = static_cast<float>(std::cos(a));
  }
}

inline void check_shape(const MatRef& m, std::int64_t rows, std::int64_t cols, const char* who, const char* what) {
  BPC_CHECK(m.rows() == rows && m.cols() == cols, who, ": ", what, " is [", m.rows(), ", ", m.cols(), "], expected [",
            rows, ", ", cols, "]");
}
inline std::int64_t non_negative_or(const Config& c, const std::string& key, std::int64_t fallback) {
  const std::int64_t v = c.int_or(key, fallback);
  BPC_CHECK(v >= 0, c.where(), ".", key, ": must be >= 0, got ", v);
  return v;
}
}  // namespace detail

/// Number of latent tokens of a clip of n_frames: n_latent (the whole clip in n_latent segments) or, with
/// frames_per_token > 0 (the time-invariant layout), ceil(n_frames / frames_per_token) clamped to
/// [1, n_latent], each token covering a fixed duration. Twin of bpc_ref.models.latent_tokens.
inline std::int64_t latent_tokens(std::int64_t n_frames, std::int64_t n_latent, std::int64_t frames_per_token) {
  if (frames_per_token <= 0) return n_latent;
  const std::int64_t n = (n_frames + frames_per_token - 1) / frames_per_token;  // ceil for n_frames >= 0
  return std::max<std::int64_t>(1, std::min(n_latent, n));
}

/// MotionVAE: nfeats, d_model, n_heads, ff_size, n_layers, n_latent, latent_dim, max_frames, optional
/// time_aligned (default false) and frames_per_token (default 0; needs time_aligned; then n_latent must be
/// ceil(max_frames / frames_per_token)).
struct VaeConfig {
  std::int64_t nfeats = 0, d_model = 0, n_heads = 0, ff_size = 0, n_layers = 0, n_latent = 0, latent_dim = 0,
               max_frames = 0;
  bool time_aligned = false;  ///< latent token i covers the i-th of n_latent equal segments (see MotionVAE)
  /// > 0: time-invariant layout, every token covers this many frames (a clip has tokens_for(T) tokens).
  std::int64_t frames_per_token = 0;
  /// Latent tokens of a clip of n_frames (n_latent unless frames_per_token is set).
  std::int64_t tokens_for(std::int64_t n_frames) const { return latent_tokens(n_frames, n_latent, frames_per_token); }
  static VaeConfig from(const Config& c) {
    VaeConfig v;
    v.time_aligned = c.bool_or("time_aligned", false);
    v.frames_per_token = detail::non_negative_or(c, "frames_per_token", 0);
    v.nfeats = detail::positive(c, "nfeats");
    v.d_model = detail::positive(c, "d_model");
    v.n_heads = detail::positive(c, "n_heads");
    v.ff_size = detail::positive(c, "ff_size");
    v.n_layers = detail::odd_layers(c);
    v.n_latent = detail::positive(c, "n_latent");
    v.latent_dim = detail::positive(c, "latent_dim");
    v.max_frames = detail::positive(c, "max_frames");
    if (v.frames_per_token > 0) {
      BPC_CHECK(v.time_aligned, c.where(), ".frames_per_token: needs time_aligned");
      const std::int64_t want = (v.max_frames + v.frames_per_token - 1) / v.frames_per_token;
      BPC_CHECK(v.n_latent == want, c.where(), ".n_latent: ", v.n_latent, " must be ceil(max_frames / frames_per_token) = ",
                want);
    }
    return v;
  }
  nn::SkipTransformerConfig transformer(bool decoder) const {
    return {d_model, n_heads, ff_size, n_layers, decoder, /*final_norm=*/true};
  }
};

/// TextEncoder: vocab_size, d_model, n_heads, ff_size, n_layers, max_words, text_dim.
struct TextEncoderConfig {
  std::int64_t vocab_size = 0, d_model = 0, n_heads = 0, ff_size = 0, n_layers = 0, max_words = 0, text_dim = 0;
  static TextEncoderConfig from(const Config& c) {
    TextEncoderConfig v;
    v.vocab_size = detail::positive(c, "vocab_size");
    v.d_model = detail::positive(c, "d_model");
    v.n_heads = detail::positive(c, "n_heads");
    v.ff_size = detail::positive(c, "ff_size");
    v.n_layers = detail::odd_layers(c);
    v.max_words = detail::positive(c, "max_words");
    v.text_dim = detail::positive(c, "text_dim");
    return v;
  }
};

/// Denoiser: n_latent, latent_dim, d_model, n_heads, ff_size, n_layers, text_dim, time_dim, guidance_dim
/// (optional as in models.py: 0 = no guidance embedding).
struct DenoiserConfig {
  std::int64_t n_latent = 0, latent_dim = 0, d_model = 0, n_heads = 0, ff_size = 0, n_layers = 0, text_dim = 0,
               time_dim = 0, guidance_dim = 0;
  static DenoiserConfig from(const Config& c) {
    DenoiserConfig v;
    v.n_latent = detail::positive(c, "n_latent");
    v.latent_dim = detail::positive(c, "latent_dim");
    v.d_model = detail::positive(c, "d_model");
    v.n_heads = detail::positive(c, "n_heads");
    v.ff_size = detail::positive(c, "ff_size");
    v.n_layers = detail::odd_layers(c);
    v.text_dim = detail::positive(c, "text_dim");
    v.time_dim = detail::positive(c, "time_dim");
    v.guidance_dim = c.int_or("guidance_dim", 0);
    BPC_CHECK(v.guidance_dim >= 0, c.where(), ".guidance_dim: must be >= 0, got ", v.guidance_dim);
    return v;
  }
};

/// PhaseEncoder: phase_dim, channels (list), kernel (odd), n_latent, latent_dim, optional frames_per_token
/// (the VAE's; default 0: always n_latent bins).
struct PhaseEncoderConfig {
  std::int64_t phase_dim = 0, kernel = 0, n_latent = 0, latent_dim = 0, frames_per_token = 0;
  std::vector<std::int64_t> channels;
  /// Pooling bins (= latent tokens) for a phase of n_frames.
  std::int64_t tokens_for(std::int64_t n_frames) const { return latent_tokens(n_frames, n_latent, frames_per_token); }
  static PhaseEncoderConfig from(const Config& c) {
    PhaseEncoderConfig v;
    v.phase_dim = detail::positive(c, "phase_dim");
    v.channels = c.at_ints("channels");
    BPC_CHECK(!v.channels.empty(), c.where(), ".channels: needs at least one convolution");
    for (auto ch : v.channels) BPC_CHECK(ch > 0, c.where(), ".channels: must be positive, got ", ch);
    v.kernel = detail::positive(c, "kernel");
    BPC_CHECK(v.kernel % 2 == 1, c.where(), ".kernel: must be odd (same-length convolutions), got ", v.kernel);
    v.n_latent = detail::positive(c, "n_latent");
    v.latent_dim = detail::positive(c, "latent_dim");
    v.frames_per_token = detail::non_negative_or(c, "frames_per_token", 0);
    return v;
  }
};

/// PhaseControlNet: denoiser (DenoiserConfig), phase_encoder (PhaseEncoderConfig), cond_hidden.
struct ControlNetConfig {
  DenoiserConfig denoiser;
  PhaseEncoderConfig phase_encoder;
  std::int64_t cond_hidden = 0;
  static ControlNetConfig from(const Config& c) {
    ControlNetConfig v;
    v.denoiser = DenoiserConfig::from(c.sub("denoiser"));
    v.phase_encoder = PhaseEncoderConfig::from(c.sub("phase_encoder"));
    v.cond_hidden = detail::positive(c, "cond_hidden");
    BPC_CHECK(v.phase_encoder.n_latent == v.denoiser.n_latent && v.phase_encoder.latent_dim == v.denoiser.latent_dim,
              c.where(), ": phase_encoder latent [", v.phase_encoder.n_latent, ", ", v.phase_encoder.latent_dim,
              "] differs from the denoiser's [", v.denoiser.n_latent, ", ", v.denoiser.latent_dim, "]");
    return v;
  }
};

/// PeriodicAutoencoder (one body part): in_channels, hidden, channels (K), window (N, odd), fps, optional norm
/// ("layer", the default: DeepPhase's LayerNorm over the window after enc_conv1 and dec_conv1; "none": no
/// norms, and no enc_norm1.* / dec_norm1.* tensors).
struct PaeConfig {
  std::int64_t in_channels = 0, hidden = 0, channels = 0, window = 0;
  double fps = 0;
  bool layer_norm = true;  ///< norm "layer" (true) or "none"
  /// From the extractor's "pae" object (which has no in_channels: it comes from the part's feature list).
  static PaeConfig from(const Config& c, std::int64_t in_channels) {
    PaeConfig v;
    v.in_channels = in_channels;
    v.hidden = detail::positive(c, "hidden");
    v.channels = detail::positive(c, "channels");
    v.window = detail::positive(c, "window");
    BPC_CHECK(v.window % 2 == 1 && v.window >= 3, c.where(), ".window: the phase window must be odd and >= 3, got ",
              v.window);
    v.fps = c.at_float("fps");
    BPC_CHECK(v.fps > 0, c.where(), ".fps: must be positive, got ", v.fps);
    const std::string norm = c.string_or("norm", "layer");
    BPC_CHECK(norm == "layer" || norm == "none", c.where(), ".norm: must be 'layer' or 'none', got '", norm, "'");
    v.layer_norm = norm == "layer";
    return v;
  }
};

/// The body parts of the phase model in manifold order (phase.py PARTS).
inline const std::vector<std::string>& phase_parts() {
  static const std::vector<std::string> p = {"left_up", "right_up", "left_low", "right_low", "trunk"};
  return p;
}

/// PhaseExtractor: parts {part: [feature indices]} for every part of phase_parts(), pae (PaeConfig without
/// in_channels), with_offset.
struct PhaseExtractorConfig {
  std::vector<std::vector<std::int64_t>> part_features;  ///< phase_parts() order
  std::vector<PaeConfig> pae;                            ///< one per part (in_channels = its feature count)
  bool with_offset = false;
  /// Optional (`root_relative`): the root joint's 3 velocity features. When given, a part's input channel c is
  /// f[idx c] - ref_scale_<part>[c] f[root (c mod 3)] + ref_offset_<part>[c] (the joint's velocity relative to
  /// the root's, phase.PhaseExtractor); empty = the plain features (models before it).
  std::vector<std::int64_t> root_relative;
  static PhaseExtractorConfig from(const Config& c) {
    PhaseExtractorConfig v;
    const Config parts = c.sub("parts"), pae = c.sub("pae");
    for (const auto& p : phase_parts()) {
      auto idx = parts.at_ints(p);
      BPC_CHECK(!idx.empty(), parts.where(), ".", p, ": a body part needs at least one feature");
      for (auto i : idx) BPC_CHECK(i >= 0, parts.where(), ".", p, ": negative feature index ", i);
      v.pae.push_back(PaeConfig::from(pae, static_cast<std::int64_t>(idx.size())));
      v.part_features.push_back(std::move(idx));
    }
    v.with_offset = c.at_bool("with_offset");
    if (c.has("root_relative")) {
      v.root_relative = c.at_ints("root_relative");
      BPC_CHECK(v.root_relative.size() == 3, c.where(), ".root_relative: expected the root's 3 velocity features, got ",
                v.root_relative.size());
      for (auto i : v.root_relative) BPC_CHECK(i >= 0, c.where(), ".root_relative: negative feature index ", i);
    }
    return v;
  }
};

}  // namespace bpc::model
