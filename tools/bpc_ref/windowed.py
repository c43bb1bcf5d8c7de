"""Reference of the windowed generation (long motions, text timelines, continuations; docs/long_motion.md):
the numbers the C++ library's Model::plan_windows and windowed Context::generate must reproduce
(golden case e2e_windowed in golden_e2e.py, test Pipeline.WindowedMatchesPython).

A motion longer than the model's window, a timeline or a prefix is generated window by window: windows of
whole latent tokens, consecutive windows of one text sharing `overlap` frames; each window's first tokens are
inpainted with the latent made so far (Model.sample_latent's inpaint) and its decoded features cross-faded
(smoothstep) over the frames it shares with what is there. Window k draws its noise from
Rng(window_seed(seed, k)). The parameter checks (and their messages) are the C++ library's; this module
assumes valid parameters.
"""
from dataclasses import dataclass
from typing import List, Optional

import torch

from .rng import Rng

DEFAULT_OVERLAP_FRAMES = 32  # C++ kDefaultOverlapFrames: as whole latent tokens
_GOLDEN = 0x9E3779B97F4A7C15  # SplitMix64's increment (rng.py)


@dataclass
class Window:
    start: int      # first frame
    frames: int
    overlap: int    # frames cross-faded from what is there into this window
    inpainted: int  # frames (whole tokens) whose latent is known
    segment: int    # timeline segment (0 without a timeline)


def window_seed(seed: int, k: int) -> int:
    """The seed of window k: the generation's seed for window 0, then the SplitMix64 output for the state
    seed + k * golden (Rng's next_u64 adds the golden step itself, hence the k - 1)."""
    if k == 0:
        return seed
    return Rng(seed + _GOLDEN * (k - 1)).next_u64()


def _round_to(x: int, q: int) -> int:
    return (x + q // 2) // q * q


def plan_windows(n: int, frames_per_token: int, max_frames: int, starts: Optional[List[int]] = None,
                 prefix_frames: int = 0, overlap_frames: int = 0, transition_frames: int = 0) -> List[Window]:
    """The windows of an n-frame windowed generation. starts: the timeline's segment start frames (None = one
    text); prefix_frames: the length of a prefix to continue (0 = none)."""
    G, P = frames_per_token, prefix_frames
    W = max_frames // G * G
    half_tokens, default_tokens = W // G // 2, max(1, DEFAULT_OVERLAP_FRAMES // G)
    O = (min(default_tokens, half_tokens) * G if overlap_frames == 0
         else max(G, _round_to(overlap_frames, G)))
    TR = (max(2, min(default_tokens // 2 * 2, half_tokens // 2 * 2)) * G if transition_frames == 0
          else max(2 * G, _round_to(transition_frames, 2 * G)))
    Pt = P // G * G
    a = [0] if not starts else [_round_to(s, G) for s in starts]
    h = TR // 2
    plan = []
    for i in range(len(a)):
        r0 = a[i] - h if i > 0 else (Pt - min(O, Pt) if P > 0 else 0)
        r1 = n if i + 1 == len(a) else a[i + 1] + h
        s, first = r0, True
        while True:
            w = Window(start=s, frames=min(W, r1 - s), overlap=0, inpainted=0, segment=i)
            if not first:
                w.overlap = w.inpainted = O
            elif i == 0 and P > 0:  # continues the prefix: every frame of it the window covers is cross-faded
                w.overlap, w.inpainted = P - s, Pt - s
            elif i > 0:
                w.overlap, w.inpainted = TR, h // G * G  # the previous text's half of the transition
            plan.append(w)
            if s + w.frames >= r1:
                break
            s += w.frames - O
            first = False
    return plan


@torch.no_grad()
def generate_windowed(model, embs, n_frames: int, seed: int, sampler: str = "lcm", steps=None, guidance=None,
                      starts: Optional[List[int]] = None, prefix=None, inpaint: bool = True, overlap_frames: int = 0,
                      transition_frames: int = 0, inpaint_ramp: Optional[int] = None):
    """model: bpc_ref.pipeline.Model with a time-invariant latent; embs: one text embedding [text_dim] per
    segment (one without a timeline); prefix: unnormalised features [P, nfeats] to continue (or None);
    inpaint_ramp: known latent tokens blended into the sampler's own at the end of each window's sampling
    (Model.sample_latent; None = the model's default for the sampler, model.json sampling.flow_inpaint_ramp
    for flow, 0 otherwise). Returns (normalised features [n_frames, nfeats], the window plan)."""
    if inpaint_ramp is None:
        inpaint_ramp = model.meta["sampling"].get("flow_inpaint_ramp", 0) if sampler == "flow" else 0
    G = model.vae.fpt
    if G <= 0:
        raise ValueError("windowed generation needs a time-invariant latent (vae frames_per_token > 0)")
    max_frames = model.vae.cfg["max_frames"]
    P = 0 if prefix is None else prefix.shape[0]
    plan = plan_windows(n_frames, G, max_frames, starts, P, overlap_frames, transition_frames)
    ld, dt = model.vae.cfg["latent_dim"], model.dtype
    zg = torch.zeros((n_frames + G - 1) // G, ld, dtype=dt)  # the un-normalised latent of the whole motion
    out = torch.zeros(n_frames, model.mean.shape[0], dtype=dt)
    if P > 0:  # the prefix's features, and the latent of its last whole tokens (up to a window)
        Pt = P // G * G
        out[:P] = model.normalise(prefix.to(dt))
        e0 = max(0, Pt - max_frames // G * G)
        mu, _ = model.vae.encode(out[e0:Pt][None])
        zg[e0 // G:e0 // G + mu.shape[1]] = mu[0]
    for k, w in enumerate(plan):
        nt, g0 = model.vae.tokens_for(w.frames), w.start // G
        known = None
        n_known = w.inpainted // G if inpaint else 0
        if n_known > 0:  # normalised with the window's rows of the latent statistics
            known = (zg[g0:g0 + n_known] - model.latent_mean[:n_known]) / model.latent_std[:n_known]
        z = model.sample_latent(embs[w.segment], nt, Rng(window_seed(seed, k)), sampler, steps, guidance,
                                inpaint=known, inpaint_ramp=inpaint_ramp)[0]
        z = z * model.latent_std[:nt] + model.latent_mean[:nt]
        zg[g0:g0 + nt] = z
        f = model.vae.decode(z[None], w.frames)[0]
        for t in range(w.frames):
            g = w.start + t
            if t < w.overlap:  # smoothstep cross-fade from what is there to this window
                x = (t + 0.5) / w.overlap
                a = x * x * (3.0 - 2.0 * x)
                out[g] = (1.0 - a) * out[g] + a * f[t]
            else:
                out[g] = f[t]
    return out, plan
