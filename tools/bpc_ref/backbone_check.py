"""Does a latent backbone model a sequence or a set, and does it keep a wave? Measures on the test split (issue 9).

    PYTHONPATH=tools /usr/bin/python3 -m bpc_ref.backbone_check --model data/model [--backbone flow]
    PYTHONPATH=tools /usr/bin/python3 -m bpc_ref.backbone_check --model data/model --run RUN --config CFG
    PYTHONPATH=tools /usr/bin/python3 -m bpc_ref.backbone_check --model data/model --waves
    PYTHONPATH=tools /usr/bin/python3 -m bpc_ref.backbone_check --model data/model --renoise 0,0.3,0.7,1

- **order sensitivity**: a real walk latent (normalised, >= 120 frames) noised to level t; the backbone's clean-latent
  prediction with the tokens in their order, and with the tokens shuffled (prediction un-shuffled afterwards);
  reported: mean squared change / mean squared prediction. A network that ignores the tokens' positions scores
  about 0 (it denoises a set); one that uses its neighbours in time scores high, at large t most.
- **clean-latent error**: at the same levels, the mean squared error of that prediction against the real latent,
  over the latents' mean square (predicting the mean scores about 1; above 1 the backbone is worse than that).
- **gait band**: the fraction of the temporal power (over tokens, Hann window, mean over latent channels) in
  the band of a 0.75-1.125 Hz gait (0.3-0.45 cycles per token at 8 frames per token and 20 fps, 0.15-0.225 at 4)
  for sampled latents of "a person walks forward" (196 frames, 8 seeds, the model's sampler defaults) and for
  the real walk latents.

- **wave return** (`--waves`, flow backbone): where the backbone loses a wave. Each real test wave's latent is
  noised to flow time t0 and integrated back to t0 = 0 with its caption (Euler, the model's flow guidance, steps
  20 t0), decoded; the waving hand's motion above 0.4 Hz (evaluate_vae.fast_motion) is compared with the real clip:
  median size (cm), median frequency (Hz) and the share of clips whose dominant frequency is >= 0.4 Hz. A backbone
  that keeps the wave scores like the real clips at every t0; one that regresses to the raise loses it as t0 grows.

- **stochastic sampling** (`--renoise RHO,...`): the same waves generated from noise (2 seeds per clip) by a flow
  sampler that re-noises each step's clean-latent prediction with a share rho of fresh noise
  (renoised_flow_sample; rho 0 = Euler): does the deterministic sampler lose the waves?
  With `--guidance G,...` the same from-noise measure is taken at each classifier-free guidance scale instead of the
  model's flow_guidance (e.g. `--renoise 0 --guidance 2.5,5.5,8`: the deterministic sampler at three scales);
  `--late G,T` adds late guidance (CFG G at the steps with t <= T).

With --run, the backbone's weights come from the run's checkpoint (flow.pt / denoiser.pt; finished or not) and the
rest from --model, so a stage can be checked while it trains. Prints one JSON line.
"""
import argparse
import json
import os

import numpy as np
import torch

from . import train as T
from .models import Denoiser
from .pipeline import Model
from .rng import Rng
from .schedule import flow_scale

TEXT = "a person walks forward"
GAIT_HZ = (0.75, 1.125)


def gait_band(frames_per_token, fps=20.0):
    """GAIT_HZ in cycles per latent token."""
    return tuple(f * frames_per_token / fps for f in GAIT_HZ)


def gait_band_fraction(z, band=gait_band(8)):
    """z [n, latent_dim] -> fraction of its temporal power (bins > 0) in `band` cycles per token."""
    z = z - z.mean(0)
    p = np.abs(np.fft.rfft(z * np.hanning(len(z))[:, None], 64, axis=0)) ** 2
    f = np.fft.rfftfreq(64)
    return float(p[(f > band[0]) & (f < band[1])].sum() / p[1:].sum())


def real_walk_latents(m, cache, split, min_frames=120):
    data = T.MotionData(cache, split)
    out = []
    for i, c in enumerate(data.clips):
        if c["content"] != "walk" or c.get("mirrored"):
            continue
        mu, _ = m.vae.encode(data.feats[i][None].to(m.dtype))
        n = mu.shape[1]
        if n >= m.vae.tokens_for(min_frames):
            out.append((mu[0] - m.latent_mean[:n]) / m.latent_std[:n])
    return out


def clean_prediction(m, kind, z, t, emb):
    """Clean-latent prediction of backbone `kind` from z [1, n, ld] noised at t in (0, 1) (flow t; DDPM step 1000 t)."""
    den = m.denoisers[kind]
    if kind == "flow":
        return z - t * den(z, torch.tensor([1000.0 * t]), emb)
    step = int(round(999 * t))
    ab = m.schedule.abar(step).item()
    return (z - (1 - ab) ** 0.5 * den(z, torch.tensor([float(step)]), emb)) / ab ** 0.5


def noised(m, kind, z, t, eps):
    if kind == "flow":
        return (1 - t) * z + t * eps
    return m.schedule.add_noise(z, eps, int(round(999 * t)))


@torch.no_grad()
def check(m, kind, cache="cache/motion", split="test", levels=(0.3, 0.6, 0.85, 0.95), seeds=8, max_clips=20):
    emb = m.embed(TEXT)[None].to(m.dtype)
    real = real_walk_latents(m, cache, split)
    g = torch.Generator().manual_seed(0)
    order, error = {}, {}
    for t in levels:
        change, size, err, var = [], [], [], []
        for z in real[:max_clips]:
            zt = noised(m, kind, z, t, torch.randn(z.shape, generator=g).to(m.dtype))
            x0 = clean_prediction(m, kind, zt[None], t, emb)[0]
            perm = torch.randperm(len(z), generator=g)
            x0s = clean_prediction(m, kind, zt[perm][None], t, emb)[0][torch.argsort(perm)]
            change.append(((x0s - x0) ** 2).mean().item())
            size.append((x0 ** 2).mean().item())
            err.append(((x0 - z) ** 2).mean().item())
            var.append((z ** 2).mean().item())
        order["%.2f" % t] = round(float(np.mean(change) / np.mean(size)), 3)
        error["%.2f" % t] = round(float(np.mean(err) / np.mean(var)), 3)
    sampler = {"ddpm": "ddim"}.get(kind, kind)
    band = gait_band(m.vae.fpt)
    n = m.vae.tokens_for(196)
    sampled = [gait_band_fraction(m.sample_latent(emb[0], n, Rng(s), sampler)[0].numpy(), band)
               for s in range(1, seeds + 1)]
    return {"backbone": kind, "real_walk_clips": len(real), "order_sensitivity": order, "clean_error": error,
            "gait_band_sampled": round(float(np.mean(sampled)), 3),
            "gait_band_real": round(float(np.mean([gait_band_fraction(z.numpy(), band) for z in real])), 3)}


WAVE_LEVELS = (0.0, 0.3, 0.6, 0.85, 1.0)


def wave_summary(rows, share_digits):
    """[(fast motion m, dominant Hz)] of the waving hands -> {clips, fast_cm, hz (medians), share_waving}."""
    from .evaluate_vae import WAVE_CUTOFF_HZ
    v = np.array(rows)
    return {"clips": len(v), "fast_cm": round(100 * float(np.median(v[:, 0])), 1),
            "hz": round(float(np.median(v[:, 1])), 2),
            "share_waving": round(float(np.mean(v[:, 1] >= WAVE_CUTOFF_HZ)), share_digits)}


@torch.no_grad()
def wave_return(m, cache="cache/motion", split="test", levels=WAVE_LEVELS, guidance=None, seed=0, max_clips=None):
    """The wave-return measure (module docstring) of the flow backbone: {"real": {...}, "t0=0.30": {...}, ...}."""
    from .evaluate_vae import WAVE_HAND, fast_motion
    from .features import recover_from_ric
    from .schedule import flow_sample
    from .skeleton import load_skeleton
    data = T.MotionData(cache, split)
    joints = load_skeleton().names
    mean, std = torch.from_numpy(data.mean).double(), torch.from_numpy(data.std).double()
    den = m.denoisers["flow"]
    g = m.meta["sampling"]["flow_guidance"] if guidance is None else guidance
    gen = torch.Generator().manual_seed(seed)

    def hand_motion(feats, j):
        return fast_motion(recover_from_ric(feats.double() * std + mean).numpy(), j)

    rows = {"real": []}
    for i, c in enumerate(data.clips):
        hand = WAVE_HAND.get(c["content"])
        if not hand or c.get("mirrored"):
            continue
        if max_clips is not None and len(rows["real"]) >= max_clips:
            break
        j = joints.index(hand)
        x = data.feats[i][None].to(m.dtype)
        mu, _ = m.vae.encode(x)
        n = mu.shape[1]
        z0 = (mu - m.latent_mean[:n]) / m.latent_std[:n]
        emb = m.embed(data.captions[i][0])[None].to(m.dtype)
        eps = torch.randn(z0.shape, generator=gen).to(m.dtype)
        rows["real"].append(hand_motion(x[0], j))
        zero = torch.zeros_like(emb)
        for t0 in levels:
            z = (1 - t0) * z0 + t0 * eps
            if t0 > 0:
                z = flow_sample(lambda zz, t, c: den(zz, torch.tensor([1000.0 * t], dtype=m.dtype), emb if c else zero),
                                z, num_steps=max(1, int(round(20 * t0))), guidance=g, t_start=t0)
            y = m.vae.decode(z * m.latent_std[:n] + m.latent_mean[:n], x.shape[1])
            rows.setdefault("t0=%.2f" % t0, []).append(hand_motion(y[0], j))
    return {k: wave_summary(v, 2) for k, v in rows.items()}


def renoised_flow_sample(v_fn, z, num_steps, guidance, rho, gen, late=(1.0, 0.0)):
    """Flow sampling from noise in which each step re-noises the clean-latent prediction to the next time, with a
    share rho of fresh noise: z_s = (1 - s) x0 + s (sqrt(1 - rho) eps + sqrt(rho) n). rho 0 is Euler (the
    library's sampler); rho > 0 is stochastic (a test of whether determinism loses the waves). late = (scale, t):
    the CFG scale of the steps at t <= late t (the library's late guidance; t 0 = off)."""
    ts = [1.0 - i / num_steps for i in range(num_steps + 1)]
    for t, s in zip(ts[:-1], ts[1:]):
        u, c = v_fn(z, t, False), v_fn(z, t, True)
        v = u + flow_scale(t, guidance, *late) * (c - u)
        x0, eps = z - t * v, z + (1 - t) * v
        if s == 0:
            return x0
        n = torch.randn(z.shape, generator=gen).to(z.dtype)
        z = (1 - s) * x0 + s * ((1 - rho) ** 0.5 * eps + rho ** 0.5 * n)
    return z


@torch.no_grad()
def waves_from_noise(m, rhos, cache="cache/motion", split="test", seeds=2, steps=20, guidance=None, late=(1.0, 0.0)):
    """`--renoise`: for each rho, the test waves generated from noise with their captions (`seeds` per clip,
    renoised_flow_sample, CFG scale `guidance` or the model's flow_guidance), measured as wave_return measures them:
    {rho: {clips, fast_cm, hz, share_waving}}."""
    from .evaluate_vae import WAVE_HAND, fast_motion
    from .features import recover_from_ric
    from .skeleton import load_skeleton
    data = T.MotionData(cache, split)
    joints = load_skeleton().names
    mean, std = torch.from_numpy(data.mean).double(), torch.from_numpy(data.std).double()
    den = m.denoisers["flow"]
    g = m.meta["sampling"]["flow_guidance"] if guidance is None else guidance
    out = {}
    for rho in rhos:
        v = []
        for i, c in enumerate(data.clips):
            hand = WAVE_HAND.get(c["content"])
            if not hand or c.get("mirrored"):
                continue
            n, frames = m.vae.tokens_for(data.feats[i].shape[0]), data.feats[i].shape[0]
            emb = m.embed(data.captions[i][0])[None].to(m.dtype)
            zero = torch.zeros_like(emb)
            for sd in range(seeds):
                gen = torch.Generator().manual_seed(1000 * sd + i)
                z = torch.randn((1, n, m.latent_mean.shape[1]), generator=gen).to(m.dtype)
                z = renoised_flow_sample(lambda zz, t, cond: den(zz, torch.tensor([1000.0 * t], dtype=m.dtype),
                                                                 emb if cond else zero), z, steps, g, rho, gen, late)
                y = m.vae.decode(z * m.latent_std[:n] + m.latent_mean[:n], frames)
                v.append(fast_motion(recover_from_ric(y[0].double() * std + mean).numpy(), joints.index(hand)))
        out["rho=%g" % rho] = wave_summary(v, 3)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", default="data/model")
    ap.add_argument("--backbone", default="flow", choices=["flow", "ddpm"])
    ap.add_argument("--run", default=None, help="take the backbone from this run's checkpoint")
    ap.add_argument("--config", default="tools/bpc_ref/configs/shipped.json", help="training config of --run")
    ap.add_argument("--cache", default="cache/motion")
    ap.add_argument("--split", default="test")
    ap.add_argument("--waves", action="store_true", help="the wave-return measure instead (flow backbone)")
    ap.add_argument("--renoise", default=None, metavar="RHO,...",
                    help="instead: waves from noise with a stochastic flow sampler per rho (e.g. 0,0.3,0.7,1)")
    ap.add_argument("--late", default=None, metavar="G,T",
                    help="with --renoise: late guidance, CFG G at the steps with flow time t <= T (docs/pipeline.md)")
    ap.add_argument("--guidance", default=None, metavar="G,...",
                    help="with --renoise: measure at each of these CFG scales instead of the model's flow_guidance")
    args = ap.parse_args(argv)
    if (args.waves or args.renoise) and args.backbone != "flow":
        ap.error("--waves / --renoise measure the flow backbone (give --backbone flow)")
    rhos = None
    if args.renoise:
        try:
            rhos = [float(r) for r in args.renoise.split(",")]
        except ValueError:
            ap.error("--renoise: a comma-separated list of numbers in [0, 1], got %r" % args.renoise)
        if not all(0.0 <= r <= 1.0 for r in rhos):
            ap.error("--renoise: every rho must be in [0, 1], got %r" % args.renoise)
    late = (1.0, 0.0)
    if args.late:
        try:
            late = tuple(float(x) for x in args.late.split(","))
        except ValueError:
            late = ()
        if rhos is None or len(late) != 2 or not 0.0 <= late[1] <= 1.0:
            ap.error("--late G,T goes with --renoise, T in [0, 1] (e.g. --renoise 0 --late 8,0.6), got %r" % args.late)
    scales = [None]
    if args.guidance:
        if rhos is None:
            ap.error("--guidance goes with --renoise (e.g. --renoise 0 --guidance 2.5,8)")
        try:
            scales = [float(g) for g in args.guidance.split(",")]
        except ValueError:
            ap.error("--guidance: a comma-separated list of numbers, got %r" % args.guidance)
        if not all(g >= 0.0 for g in scales):
            ap.error("--guidance: every scale must be >= 0, got %r" % args.guidance)
    torch.set_num_threads(1)
    m = Model(args.model)
    out = {"model": args.model}
    if args.run:
        with open(args.config) as f:
            cfg = json.load(f)
        stage = {"ddpm": "denoiser", "flow": "flow"}[args.backbone]
        ck = torch.load(os.path.join(args.run, stage + ".pt"))
        den = Denoiser(T.denoiser_cfg(cfg, backbone=args.backbone))
        den.load_state_dict(ck["modules"][stage])
        den.eval()
        m.denoisers[args.backbone] = den
        out.update(run=args.run, step=ck["step"])
    if rhos is not None and args.guidance:
        out.update(waves_from_noise={"guidance=%g" % g: waves_from_noise(m, rhos, args.cache, args.split, guidance=g,
                                                                          late=late) for g in scales})
    elif rhos is not None:
        out.update(waves_from_noise=waves_from_noise(m, rhos, args.cache, args.split, late=late))
    elif args.waves:
        out.update(wave_return=wave_return(m, args.cache, args.split))
    else:
        out.update(check(m, args.backbone, args.cache, args.split))
    print(json.dumps(out))


if __name__ == "__main__":
    main()
