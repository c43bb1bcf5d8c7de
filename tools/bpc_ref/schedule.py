"""Noise schedule and the three samplers (DDIM with CFG, LCM 1-4 steps, rectified-flow Euler with CFG).

The samplers take a `model(z, timesteps) -> prediction` closure so that the same code drives the backbone
alone or backbone + Phase ControlNet. Noise is passed in (list of tensors) so that the C++ side can be fed
exactly the same numbers; see `bpc_ref.rng` for the portable generator both sides use.
"""
import math

import torch


class DDPMSchedule:
    """scaled_linear betas (MLD / MotionLCM): beta = linspace(sqrt(b0), sqrt(b1), T)^2."""

    def __init__(self, num_train_steps=1000, beta_start=0.00085, beta_end=0.012):
        self.num_train_steps = num_train_steps
        betas = torch.linspace(math.sqrt(beta_start), math.sqrt(beta_end), num_train_steps, dtype=torch.float64) ** 2
        self.alphas_cumprod = torch.cumprod(1.0 - betas, dim=0)

    def abar(self, t):
        return self.alphas_cumprod[t]

    def add_noise(self, z0, noise, t):
        a = self.alphas_cumprod.to(z0.device)[t].to(z0.dtype).view(-1, *([1] * (z0.dim() - 1)))
        return a.sqrt() * z0 + (1 - a).sqrt() * noise


def ddim_timesteps(num_steps, num_train_steps=1000, steps_offset=1):
    """diffusers DDIMScheduler 'leading' spacing with steps_offset: [981, 961, ..., 1] for 50 steps."""
    ratio = num_train_steps // num_steps
    return [i * ratio + steps_offset for i in reversed(range(num_steps))]


def ddim_sample(eps_fn, z, schedule, num_steps=50, guidance=7.5, steps_offset=1):
    """eps_fn(z, t, cond: bool) -> epsilon. eta = 0; CFG eps = u + s (c - u); set_alpha_to_one = False
    (the final step uses abar[0])."""
    ratio = schedule.num_train_steps // num_steps
    for t in ddim_timesteps(num_steps, schedule.num_train_steps, steps_offset):
        eps_c = eps_fn(z, t, True)
        eps = eps_c if guidance == 1.0 else (lambda u: u + guidance * (eps_c - u))(eps_fn(z, t, False))
        a = schedule.abar(t).item()
        prev = t - ratio
        a_prev = schedule.abar(prev).item() if prev >= 0 else schedule.abar(0).item()
        x0 = (z - math.sqrt(1 - a) * eps) / math.sqrt(a)
        z = math.sqrt(a_prev) * x0 + math.sqrt(1 - a_prev) * eps
    return z


LCM_TIMESTEPS = {1: [799], 2: [699, 299], 4: [699, 399, 299, 299]}


def lcm_boundary(t, sigma_data=0.5, timestep_scaling=10.0):
    s = timestep_scaling * t
    c_skip = sigma_data ** 2 / (s ** 2 + sigma_data ** 2)
    c_out = s / math.sqrt(s ** 2 + sigma_data ** 2)
    return c_skip, c_out


def lcm_sample(eps_fn, z, schedule, timesteps, noises=()):
    """eps_fn(z, t) -> epsilon of the guidance-embedded student. noises: one tensor per re-noising
    (len(timesteps) - 1)."""
    if len(noises) < len(timesteps) - 1:
        raise ValueError("LCM with %d steps needs %d re-noising tensors" % (len(timesteps), len(timesteps) - 1))
    for i, t in enumerate(timesteps):
        eps = eps_fn(z, t)
        a = schedule.abar(t).item()
        x0 = (z - math.sqrt(1 - a) * eps) / math.sqrt(a)
        c_skip, c_out = lcm_boundary(t)
        denoised = c_out * x0 + c_skip * z
        if i + 1 < len(timesteps):
            a_next = schedule.abar(timesteps[i + 1]).item()
            z = math.sqrt(a_next) * denoised + math.sqrt(1 - a_next) * noises[i]
        else:
            z = denoised
    return z


def flow_scale(t, guidance, late_guidance=1.0, late_t=0.0):
    """The CFG scale of a flow step at time t: `guidance`, or `late_guidance` at t <= late_t (late guidance)."""
    return late_guidance if t <= late_t else guidance


def flow_sample(v_fn, z, num_steps=10, guidance=5.0, t_start=1.0, late_guidance=1.0, late_t=0.0):
    """Euler from t = t_start (1: noise) to t = 0 (data): z <- z + (t_next - t) v; CFG v = u + s (c - u) with
    s = guidance, or late_guidance at the steps with t <= late_t (late guidance: the low-noise steps, where the fine
    detail forms; late_t 0 = off; samplers.hpp LateGuidance). v_fn(z, t, cond) gets t in [0, 1]. t_start < 1
    continues from a partly noised z (backbone_check --waves)."""
    ts = [t_start * (1.0 - i / num_steps) for i in range(num_steps + 1)]
    for t, t_next in zip(ts[:-1], ts[1:]):
        g = flow_scale(t, guidance, late_guidance, late_t)
        v_c = v_fn(z, t, True)
        v = v_c if g == 1.0 else (lambda u: u + g * (v_c - u))(v_fn(z, t, False))
        z = z + (t_next - t) * v
    return z
