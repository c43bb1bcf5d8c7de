// bpc/sampler/samplers.hpp - DDIM (eta 0, classifier-free guidance), LCM (1-4 steps, guidance embedded in
// the model) and rectified-flow Euler (with CFG): the C++ twins of tools/bpc_ref/schedule.py's ddim_sample,
// lcm_sample and flow_sample.
//
// The model enters as a callable
//     void predict(const Mat& z, double timestep, bool conditional, Mat& out)
// that writes its prediction (epsilon for DDIM / LCM, velocity for flow) into `out` (same shape as z; the
// callable may resize it). `timestep` is the integer DDPM timestep (as a double) for DDIM / LCM and the
// flow time in [0, 1] for flow. `conditional` = false asks for the unconditional branch of CFG; LCM
// always calls with true. A callable that also has the overload
//     void predict(const Mat& z, double timestep, CfgPair, Mat& out_conditional, Mat& out_unconditional)
// gets both branches of a guided DDIM / flow step in that one call (so it can run them as one batched pass);
// without it the sampler makes the two calls. The same sampler code therefore drives the backbone alone or backbone +
// Phase ControlNet: the callable decides. The callable is a template parameter (no std::function, no
// allocation): any lambda or functor works.
//
// Noise: the initial latent z_T is passed in (make it with Rng::normal_mat or copy it from elsewhere).
// LCM's re-noising between steps takes either explicit tensors or an Rng; with an Rng, noise i is one
// rng.normal_mat(rows, cols) call, drawn in step order (so a generation that draws z_T and then the
// re-noising tensors from one Rng reproduces the Python that does the same with bpc_ref.rng.Rng).
//
// Arithmetic: latents are float32; the scalar coefficients are computed in float64 exactly as the Python
// computes them and applied element-wise in float32.
#pragma once

#include <cmath>
#include <string>
#include <type_traits>
#include <vector>

#include "bpc/core/error.hpp"
#include "bpc/core/tensor.hpp"
#include "bpc/sampler/rng.hpp"
#include "bpc/sampler/schedule.hpp"

namespace bpc {

/// Scratch buffers of the samplers. Keep one per thread and pass it to every call to avoid allocations
/// after the first generation of a given latent shape.
struct SamplerScratch {
  Mat pred_c;  ///< conditional prediction
  Mat pred_u;  ///< unconditional prediction
  Mat noise;   ///< LCM re-noising tensor drawn from an Rng
};

/// Tag of the two-branch predict overload (the classifier-free-guidance pair in one call).
struct CfgPair {};

namespace detail {
inline void check_pred(const Mat& z, const Mat& p, const char* who) {
  BPC_CHECK(p.rows() == z.rows() && p.cols() == z.cols(), who, ": the model returned a [", p.rows(), ", ", p.cols(),
            "] prediction for a [", z.rows(), ", ", z.cols(), "] latent");
}
// pred_c <- u + g (c - u), in place on pred_c.
inline void cfg_combine(Mat& pred_c, const Mat& pred_u, double guidance) {
  const float g = static_cast<float>(guidance);
  pred_c = pred_u + g * (pred_c - pred_u);
}
// Both CFG branches into s.pred_c / s.pred_u: one call when the callable takes a CfgPair, else two.
template <class Predict>
void predict_pair(Predict& predict, const Mat& z, double t, SamplerScratch& s, const char* who) {
  if constexpr (std::is_invocable_v<Predict&, const Mat&, double, CfgPair, Mat&, Mat&>) {
    predict(z, t, CfgPair{}, s.pred_c, s.pred_u);
  } else {
    predict(z, t, true, s.pred_c);
    predict(z, t, false, s.pred_u);
  }
  check_pred(z, s.pred_c, who);
  check_pred(z, s.pred_u, who);
}

}  // namespace detail

/// DDIM, eta = 0, with classifier-free guidance eps = u + s (c - u) (no unconditional call when
/// guidance == 1). Timesteps: ddim_timesteps(num_steps, T, steps_offset); the step after timestep t
/// goes to t - T / num_steps, and the last one to abar[0] (set_alpha_to_one = false), as schedule.py.
/// z holds z_T on entry and the sample on return.
template <class Predict>
void ddim_sample(Predict&& predict, Mat& z, const DDPMSchedule& schedule, int num_steps = 50, double guidance = 7.5,
                 int steps_offset = 1, SamplerScratch* scratch = nullptr) {
  SamplerScratch local;
  SamplerScratch& s = scratch ? *scratch : local;
  const int T = schedule.num_train_steps();
  const int ratio = T / num_steps;
  for (int t : ddim_timesteps(num_steps, T, steps_offset)) {
    if (guidance != 1.0) {
      detail::predict_pair(predict, z, static_cast<double>(t), s, "DDIM");
      detail::cfg_combine(s.pred_c, s.pred_u, guidance);
    } else {
      predict(static_cast<const Mat&>(z), static_cast<double>(t), true, s.pred_c);
      detail::check_pred(z, s.pred_c, "DDIM");
    }
    const double a = schedule.abar(t);
    const int prev = t - ratio;
    const double a_prev = prev >= 0 ? schedule.abar(prev) : schedule.abar(0);
    // x0 = (z - sqrt(1 - a) eps) / sqrt(a); z = sqrt(a_prev) x0 + sqrt(1 - a_prev) eps
    const float c1 = static_cast<float>(std::sqrt(1 - a)), inv = static_cast<float>(1.0 / std::sqrt(a));
    const float c2 = static_cast<float>(std::sqrt(a_prev)), c3 = static_cast<float>(std::sqrt(1 - a_prev));
    z = c2 * ((z - c1 * s.pred_c) * inv) + c3 * s.pred_c;
  }
}

/// Core of LCM: `noise_for(i, out)` fills re-noising tensor i (0-based, len(timesteps) - 1 of them).
template <class Predict, class NoiseFn>
void lcm_sample_with(Predict&& predict, Mat& z, const DDPMSchedule& schedule, const std::vector<int>& timesteps,
                     NoiseFn&& noise_for, SamplerScratch* scratch = nullptr) {
  BPC_CHECK(!timesteps.empty(), "LCM: empty timestep list");
  for (int t : timesteps)
    BPC_CHECK(t >= 0 && t < schedule.num_train_steps(), "LCM: timestep ", t, " outside [0, ", schedule.num_train_steps(), ")");
  SamplerScratch local;
  SamplerScratch& s = scratch ? *scratch : local;
  for (size_t i = 0; i < timesteps.size(); ++i) {
    const int t = timesteps[i];
    predict(static_cast<const Mat&>(z), static_cast<double>(t), true, s.pred_c);
    detail::check_pred(z, s.pred_c, "LCM");
    const double a = schedule.abar(t);
    const LcmBoundary b = lcm_boundary(static_cast<double>(t));
    // denoised = c_out x0 + c_skip z, x0 = (z - sqrt(1 - a) eps) / sqrt(a)
    const float c1 = static_cast<float>(std::sqrt(1 - a)), inv = static_cast<float>(1.0 / std::sqrt(a));
    const float co = static_cast<float>(b.c_out), cs = static_cast<float>(b.c_skip);
    z = co * ((z - c1 * s.pred_c) * inv) + cs * z;
    if (i + 1 < timesteps.size()) {
      const double an = schedule.abar(timesteps[i + 1]);
      const Mat& n = noise_for(i, s.noise);
      BPC_CHECK(n.rows() == z.rows() && n.cols() == z.cols(), "LCM: re-noising tensor ", i, " is [", n.rows(), ", ",
                n.cols(), "] but the latent is [", z.rows(), ", ", z.cols(), "]");
      z = static_cast<float>(std::sqrt(an)) * z + static_cast<float>(std::sqrt(1 - an)) * n;
    }
  }
}

/// LCM with explicit re-noising tensors: noises[i] (same shape as z) re-noises to timesteps[i + 1].
/// Throws bpc::Error when fewer than timesteps.size() - 1 tensors are given (as schedule.py).
template <class Predict>
void lcm_sample(Predict&& predict, Mat& z, const DDPMSchedule& schedule, const std::vector<int>& timesteps,
                const std::vector<Mat>& noises, SamplerScratch* scratch = nullptr) {
  BPC_CHECK(timesteps.empty() || noises.size() + 1 >= timesteps.size(), "LCM with ", timesteps.size(), " steps needs ",
            timesteps.size() - 1, " re-noising tensors, got ", noises.size());
  lcm_sample_with(predict, z, schedule, timesteps, [&](size_t i, Mat&) -> const Mat& { return noises[i]; }, scratch);
}

/// LCM drawing each re-noising tensor from `rng` (one rng.normal_mat(z.rows(), z.cols()) per step, in order).
template <class Predict>
void lcm_sample(Predict&& predict, Mat& z, const DDPMSchedule& schedule, const std::vector<int>& timesteps, Rng& rng,
                SamplerScratch* scratch = nullptr) {
  const Eigen::Index r = z.rows(), c = z.cols();
  lcm_sample_with(
      predict, z, schedule, timesteps,
      [&](size_t, Mat& buf) -> const Mat& {
        buf.resize(r, c);
        rng.normal(buf.data(), static_cast<size_t>(r * c));
        return buf;
      },
      scratch);
}

/// Late guidance of the flow sampler: the CFG scale of the steps at flow time t <= `until_t` (the low-noise end,
/// where the fine detail of a motion forms, e.g. a wave's oscillation); `until_t` 0 = off (every step evaluates at
/// t >= 1 / N > 0). docs/pipeline.md "Late guidance".
struct LateGuidance {
  double guidance = 1.0;
  double until_t = 0.0;
};

/// Rectified-flow Euler from t = 1 (noise) to t = 0 (data) in num_steps uniform steps: t_i = 1 - i / N,
/// z <- z + (t_{i+1} - t_i) v with CFG v = u + s (c - u) (no unconditional call when the step's scale is 1);
/// the scale is `guidance`, or late.guidance at the steps with t_i <= late.until_t.
/// The model gets t_i in [0, 1]. z holds the noise on entry and the sample on return.
template <class Predict>
void flow_sample(Predict&& predict, Mat& z, int num_steps = 10, double guidance = 5.0, SamplerScratch* scratch = nullptr,
                 const LateGuidance& late = {}) {
  BPC_CHECK(num_steps >= 1, "flow: number of steps must be >= 1, got ", num_steps);
  SamplerScratch local;
  SamplerScratch& s = scratch ? *scratch : local;
  for (int i = 0; i < num_steps; ++i) {
    const double t = 1.0 - static_cast<double>(i) / num_steps;
    const double t_next = 1.0 - static_cast<double>(i + 1) / num_steps;
    const double scale = t <= late.until_t ? late.guidance : guidance;
    if (scale != 1.0) {
      detail::predict_pair(predict, z, t, s, "flow");
      detail::cfg_combine(s.pred_c, s.pred_u, scale);
    } else {
      predict(static_cast<const Mat&>(z), t, true, s.pred_c);
      detail::check_pred(z, s.pred_c, "flow");
    }
    z += static_cast<float>(t_next - t) * s.pred_c;
  }
}

/// Which sampler a generation uses.
enum class SamplerKind { DDIM, LCM, Flow };

/// Parses "ddim", "lcm" or "flow"; throws bpc::Error naming the text and the accepted names.
inline SamplerKind sampler_kind_from_string(const std::string& s) {
  if (s == "ddim") return SamplerKind::DDIM;
  if (s == "lcm") return SamplerKind::LCM;
  if (s == "flow") return SamplerKind::Flow;
  fail("unknown sampler '", s, "' (known: ddim, flow, lcm)");
}

/// Lower-case name of a sampler kind.
inline const char* sampler_kind_name(SamplerKind k) {
  return k == SamplerKind::DDIM ? "ddim" : k == SamplerKind::LCM ? "lcm" : "flow";
}

/// Settings of one sampling run (what the C API's params struct maps to).
struct SamplerConfig {
  SamplerKind kind = SamplerKind::LCM;
  int num_steps = 1;               ///< DDIM steps (50 in MLD), LCM steps (1, 2, 4), flow Euler steps
  double guidance = 7.5;           ///< CFG scale for DDIM and flow (unused by LCM: w is embedded in the model)
  int steps_offset = 1;            ///< DDIM steps_offset
  std::vector<int> lcm_timesteps;  ///< LCM timesteps; empty = lcm_timesteps(num_steps)
  LateGuidance late;               ///< flow: the CFG scale of the low-noise steps (off by default)
};

/// Runs the sampler of `cfg` on z (z_T in, sample out). `rng` supplies LCM's re-noising tensors (nullptr:
/// an LCM run with more than one step is an error). The schedule is unused by flow.
template <class Predict>
void sample(const SamplerConfig& cfg, Predict&& predict, Mat& z, const DDPMSchedule& schedule, Rng* rng,
            SamplerScratch* scratch = nullptr) {
  switch (cfg.kind) {
    case SamplerKind::DDIM:
      ddim_sample(predict, z, schedule, cfg.num_steps, cfg.guidance, cfg.steps_offset, scratch);
      return;
    case SamplerKind::LCM: {
      const std::vector<int> ts = cfg.lcm_timesteps.empty() ? lcm_timesteps(cfg.num_steps) : cfg.lcm_timesteps;
      if (ts.size() > 1) {
        BPC_CHECK(rng != nullptr, "LCM with ", ts.size(), " steps needs an Rng for the re-noising");
        lcm_sample(predict, z, schedule, ts, *rng, scratch);
      } else {
        lcm_sample(predict, z, schedule, ts, std::vector<Mat>{}, scratch);
      }
      return;
    }
    case SamplerKind::Flow:
      flow_sample(predict, z, cfg.num_steps, cfg.guidance, scratch, cfg.late);
      return;
  }
}

}  // namespace bpc
