// bpc/sampler/schedule.hpp - the DDPM noise schedule and the timestep tables of the samplers
// (tools/bpc_ref/schedule.py: DDPMSchedule, ddim_timesteps, LCM_TIMESTEPS, lcm_boundary).
//
// scaled_linear betas (MLD / MotionLCM): beta_i = linspace(sqrt(b0), sqrt(b1), T)_i^2, alphas_cumprod =
// cumprod(1 - beta), all in float64. The linspace uses torch's two-sided formula (start + i step for the
// first half, end - (T - 1 - i) step for the second); it agrees with torch.linspace to an ulp or so
// (torch's vectorised path rounds some entries differently), i.e. alphas_cumprod to ~1e-15 relative.
#pragma once

#include <cmath>
#include <string>
#include <vector>

#include "bpc/core/error.hpp"
#include "bpc/core/tensor.hpp"

namespace bpc {

/// DDPM schedule: num_train_steps betas, scaled_linear from beta_start to beta_end (float64).
class DDPMSchedule {
 public:
  /// Builds the schedule (defaults: 1000 steps, 0.00085 -> 0.012, as MLD / MotionLCM).
  /// Throws bpc::Error for num_train_steps < 2 or betas outside (0, 1).
  explicit DDPMSchedule(int num_train_steps = 1000, double beta_start = 0.00085, double beta_end = 0.012)
      : num_train_steps_(num_train_steps) {
    BPC_CHECK(num_train_steps >= 2, "DDPMSchedule: num_train_steps must be >= 2, got ", num_train_steps);
    BPC_CHECK(beta_start > 0 && beta_end > 0 && beta_start < 1 && beta_end < 1,
              "DDPMSchedule: betas must lie in (0, 1), got ", beta_start, " and ", beta_end);
    const double s0 = std::sqrt(beta_start), s1 = std::sqrt(beta_end);
    const int n = num_train_steps;
    const double step = (s1 - s0) / (n - 1);
    const int half = n / 2;
    alphas_cumprod_.resize(n);
    double acc = 1.0;
    for (int i = 0; i < n; ++i) {
      const double r = i < half ? s0 + step * i : s1 - step * (n - i - 1);
      acc *= 1.0 - r * r;
      alphas_cumprod_[i] = acc;
    }
  }

  /// Number of training steps T (timesteps are 0 .. T-1).
  int num_train_steps() const { return num_train_steps_; }
  /// alpha-bar of timestep t (cumulative product of 1 - beta up to t). Throws for t outside [0, T).
  double abar(int t) const {
    BPC_CHECK(t >= 0 && t < num_train_steps_, "DDPMSchedule: timestep ", t, " outside [0, ", num_train_steps_, ")");
    return alphas_cumprod_[t];
  }
  /// All alphas_cumprod (float64, T values).
  const std::vector<double>& alphas_cumprod() const { return alphas_cumprod_; }

  /// Forward diffusion: out = sqrt(abar_t) z0 + sqrt(1 - abar_t) noise (same shapes required).
  Mat add_noise(const Mat& z0, const Mat& noise, int t) const {
    BPC_CHECK(z0.rows() == noise.rows() && z0.cols() == noise.cols(), "DDPMSchedule::add_noise: z0 is [", z0.rows(),
              ", ", z0.cols(), "] but noise is [", noise.rows(), ", ", noise.cols(), "]");
    const double a = abar(t);
    return static_cast<float>(std::sqrt(a)) * z0 + static_cast<float>(std::sqrt(1 - a)) * noise;
  }

 private:
  int num_train_steps_;
  std::vector<double> alphas_cumprod_;
};

/// DDIM timesteps, diffusers 'leading' spacing with steps_offset: ratio = T / num_steps (integer division),
/// t_i = (num_steps - 1 - i) ratio + steps_offset, e.g. [981, 961, ..., 1] for 50 steps of 1000.
/// Throws bpc::Error when num_steps is not in [1, T] or a timestep falls outside [0, T).
inline std::vector<int> ddim_timesteps(int num_steps, int num_train_steps = 1000, int steps_offset = 1) {
  BPC_CHECK(num_steps >= 1 && num_steps <= num_train_steps, "DDIM: number of steps must be in [1, ", num_train_steps,
            "], got ", num_steps);
  const int ratio = num_train_steps / num_steps;
  std::vector<int> ts;
  ts.reserve(num_steps);
  for (int i = num_steps - 1; i >= 0; --i) {
    const int t = i * ratio + steps_offset;
    BPC_CHECK(t >= 0 && t < num_train_steps, "DDIM: timestep ", t, " (", num_steps, " steps, offset ", steps_offset,
              ") outside [0, ", num_train_steps, ")");
    ts.push_back(t);
  }
  return ts;
}

/// MotionLCM V2 timestep table (schedule.py LCM_TIMESTEPS): 1 -> [799], 2 -> [699, 299],
/// 4 -> [699, 399, 299, 299]. Throws bpc::Error for any other step count (naming the ones available);
/// pass an explicit list to the LCM sampler for other schedules.
inline std::vector<int> lcm_timesteps(int num_steps) {
  switch (num_steps) {
    case 1: return {799};
    case 2: return {699, 299};
    case 4: return {699, 399, 299, 299};
    default: fail("LCM: no timestep table for ", num_steps, " steps (available: 1, 2, 4; or pass the timesteps)");
  }
}

/// LCM boundary-condition coefficients for timestep t: s = scaling t, c_skip = sd^2 / (s^2 + sd^2),
/// c_out = s / sqrt(s^2 + sd^2).
struct LcmBoundary {
  double c_skip;  ///< weight of z_t
  double c_out;   ///< weight of the predicted x0
};

/// lcm_boundary of schedule.py (sigma_data 0.5, timestep_scaling 10 by default).
inline LcmBoundary lcm_boundary(double t, double sigma_data = 0.5, double timestep_scaling = 10.0) {
  const double s = timestep_scaling * t;
  const double sd2 = sigma_data * sigma_data;
  return {sd2 / (s * s + sd2), s / std::sqrt(s * s + sd2)};
}

}  // namespace bpc
