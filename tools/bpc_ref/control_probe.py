"""Fast closed-loop probe of a Phase ControlNet, for use during Stage II training (issue 10).

The full measurement is `bpc_ref.results` (C++ generation, every part and scale, ~20 min). This probe answers
"does the control respond yet?" in about a minute, in Python, on a training run's latest checkpoints:

    PYTHONPATH=tools /usr/bin/python3 -m bpc_ref.control_probe --run /work/runs/X --backbone lcm [--clips 8]

Test split only. For each case (a test clip whose content moves the part), the clip's own phase is extracted,
edited (A x 0.5 / x 1.5, F x 0.5 / x 1.5, S + 0.25), and the motion is generated from the same noise with the
identity and the edited phase. Measures, all on joint positions from `features.recover_from_ric`:
  amp    root-relative pose-std ratio of the edited part (edited / identity); the command is the target
  freq   dominant-frequency ratio of the part's root-relative velocity (control_metrics)
  lag    S edits: cross-correlation lag of the part's root-relative positions, in cycles of its frequency
  ext A  the extractor's mean A ratio of the edited part (closed loop)
  local  RMS position change of the other parts / of the edited part
  ident  identity control vs no control, RMS joint distance, as a fraction of what a new seed changes
Prints one table; --json writes the numbers.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import random

import numpy as np
import torch

from . import control_metrics as CM
from .features import recover_from_ric
from .phase import PARTS, apply_edits, manifold
from .skeleton import load_skeleton

RIGHT_ARM = ["wave-right-hand", "wave-both-hands", "byebye", "call", "raise-up-right-hand"]
LOCOMOTION = ["walk", "run", "dash", "walk-back", "walk-left", "walk-right"]
COMMANDS = [("right_up", "A", 0.5), ("right_up", "A", 1.5), ("right_up", "F", 0.5), ("right_up", "F", 1.5),
            ("right_up", "S", 0.25), ("legs", "A", 0.5), ("legs", "A", 1.5), ("legs", "F", 0.5),
            ("legs", "F", 1.5)]


class RunGenerator:
    """Generation with a run folder's checkpoints (the latest, final or not): VAE, text encoder, extractor,
    backbone (LCM EMA or flow) and the ControlNet control-<backbone>.pt (absent: no control)."""

    def __init__(self, run, config, backbone="lcm", controlnet_path=None):
        from .models import Denoiser, MotionVAE, PhaseControlNet, TextEncoder, Vocabulary
        from .phase import PhaseExtractor
        from .schedule import DDPMSchedule
        from . import train as T
        cfg = json.load(open(config))
        self.cfg, self.kind = cfg, backbone
        ld = lambda n: torch.load(os.path.join(run, n + ".pt"))
        vk = ld("vae")
        self.vae = MotionVAE(cfg["vae"])
        self.vae.load_state_dict(vk["modules"]["vae"])
        self.lmean, self.lstd = vk["latent_mean"], vk["latent_std"]
        tk = ld("text")
        self.vocab = Vocabulary([])
        self.vocab.words = tk["vocab"]
        self.vocab.index = {w: i for i, w in enumerate(self.vocab.words)}
        self.text = TextEncoder(T.text_cfg(cfg, self.vocab))
        self.text.load_state_dict(tk["modules"]["text"])
        self.ext = PhaseExtractor(T.phase_cfg(cfg))
        self.ext.load_state_dict(ld("pae")["modules"]["extractor"])
        gdim = cfg["lcm"]["guidance_dim"] if backbone == "lcm" else 0
        self.den = Denoiser(T.denoiser_cfg(cfg, gdim, backbone))
        self.den.load_state_dict(ld(backbone)["modules"]["ema" if backbone == "lcm" else "flow"])
        self.cn = None
        path = controlnet_path or os.path.join(run, "control-%s.pt" % backbone)
        if os.path.exists(path):
            self.cn = PhaseControlNet(T.controlnet_cfg(cfg, backbone))
            self.cn.load_state_dict(torch.load(path)["modules"]["controlnet"])
        for m in (self.vae, self.text, self.ext, self.den) + ((self.cn,) if self.cn else ()):
            m.eval()
        self.schedule = DDPMSchedule()
        self.with_b = cfg["phase"]["with_offset"]

    @torch.no_grad()
    def embed(self, caption):
        from .train import encode_texts
        ids, mask = encode_texts(self.vocab, [caption], self.cfg["text_encoder"]["max_words"])
        return self.text(ids, mask)

    @torch.no_grad()
    def extract(self, feats_norm):
        return {k: v[0] for k, v in self.ext.extract(feats_norm[None]).items()}

    @torch.no_grad()
    def generate(self, emb, n_frames, seed, phase=None, ref_phase=None, gain=1.0):
        """Normalised features [T, D], sampled as the library samples (schedule.lcm_sample at the model's LCM
        time steps, w = sampling.lcm_guidance; schedule.flow_sample with CFG sampling.flow_guidance);
        phase = manifold [T, D_phase] or None. ref_phase (relative control, a probe-only experiment; the library
        does not sample this way): the prediction is the uncontrolled one plus gain x (controlled with `phase` -
        controlled with ref_phase), so that phase == ref_phase reproduces the uncontrolled motion exactly."""
        from .schedule import LCM_TIMESTEPS, flow_sample, lcm_sample
        n, ldim = self.vae.tokens_for(n_frames), self.cfg["vae"]["latent_dim"]
        g = torch.Generator().manual_seed(seed)
        z = torch.randn(1, n, ldim, generator=g)
        embed = lambda ph: self.cn.control_embedding(ph[None].float(), torch.tensor([n_frames]))
        control = None if phase is None else embed(phase)
        ref = None if ref_phase is None or phase is None else embed(ref_phase)

        def controlled(zz, t, e, w, c):
            return self.den(zz, t, e, guidance=w, residuals=None if c is None else self.cn(zz, t, e, c, guidance=w))

        def predict(zz, t, e, w=None):
            if ref is None:
                return controlled(zz, t, e, w, control)
            return controlled(zz, t, e, w, None) + gain * (controlled(zz, t, e, w, control) - controlled(zz, t, e, w, ref))

        s = self.cfg["sampling"]
        if self.kind == "lcm":
            w = torch.tensor([float(s["lcm_guidance"])])
            ts = LCM_TIMESTEPS[s["lcm_steps"]]
            noises = [torch.randn(1, n, ldim, generator=g) for _ in ts[1:]]
            z = lcm_sample(lambda zz, t: predict(zz, torch.tensor([float(t)]), emb, w), z, self.schedule, ts, noises)
        else:
            zero = torch.zeros_like(emb)
            z = flow_sample(lambda zz, t, c: predict(zz, torch.tensor([1000.0 * t]), emb if c else zero), z,
                            s["flow_steps"], s["flow_guidance"])
        z = z * self.lstd[:n] + self.lmean[:n]
        return self.vae.decode(z, n_frames)[0]


def _positions(feats_norm, data):
    return recover_from_ric(feats_norm.numpy() * data.std + data.mean)


def _rel(pos, joints):
    return pos[:, joints] - pos[:, :1]


def _lag_cycles(a, b, hz, fps):
    """Lag (cycles) of b behind a (positive: b shows later what a shows), from the cross-correlation of the
    mean-removed signals [T, C], searched within +-0.6 cycles."""
    a = a.reshape(len(a), -1) - a.reshape(len(a), -1).mean(0)
    b = b.reshape(len(b), -1) - b.reshape(len(b), -1).mean(0)
    period = fps / hz
    kmax = max(1, min(len(a) // 2, int(round(0.6 * period))))
    best, best_k = -np.inf, 0
    for k in range(-kmax, kmax + 1):
        x, y = (a[: len(a) - k], b[k:]) if k >= 0 else (a[-k:], b[: len(b) + k])
        c = float((x * y).sum() / max(1, len(x)))
        if c > best:
            best, best_k = c, k
    return best_k / period


def choose_cases(data, n_clips, seed=0):
    rng = random.Random(seed)
    out = {}
    for key, contents in (("right_up", RIGHT_ARM), ("legs", LOCOMOTION)):
        pool = [i for i, c in enumerate(data.clips) if c["content"] in contents and data.lengths[i] >= 48]
        out[key] = sorted(rng.sample(pool, min(n_clips, len(pool))))
    return out


def run_probe(gen, data, n_clips=8, seed=0, log=print, relative=False, gain=1.0, own=False):
    """relative: edits as relative control (RunGenerator.generate's ref_phase = the unedited phase, times
    gain); else absolute (the edited phase alone drives the ControlNet). own: the user's workflow of
    `bpc generate --edit` (the phase edited is that of the uncontrolled motion, and the edit is measured
    against the uncontrolled motion); else the paper's (the test clip's phase, edited vs unedited control)."""
    skel = load_skeleton()
    rel = lambda ph: dict(ref_phase=ph, gain=gain) if relative else {}
    cases = choose_cases(data, n_clips, seed)
    rows = {c: {"amp": [], "freq": [], "lag": [], "extA": [], "local": []} for c in COMMANDS}
    ident, ident_own = [], []
    for key, idx in cases.items():
        joints = skel.part(key)
        others = [j for j in range(skel.n_joints) if j not in joints and j != 0]
        for i in idx:
            feats = data.feats[i]
            n = feats.shape[0]
            emb = gen.embed(data.captions[i][0])
            sd = 1000 + i
            free_feats = gen.generate(emb, n, sd)
            free = _positions(free_feats, data)
            own_params = gen.extract(free_feats)
            params = own_params if own else gen.extract(feats)
            base_phase = manifold(params, gen.with_b)
            base = free_feats if own else gen.generate(emb, n, sd, base_phase, **rel(base_phase))
            pb = _positions(base, data)
            if key == "right_up":   # identity drift, once per clip: the clip's phase / the motion's own phase
                other = _positions(gen.generate(emb, n, sd + 7), data)
                d_seed = max(np.sqrt(((other - free) ** 2).sum(-1).mean()), 1e-9)
                dist = lambda p: np.sqrt(((p - free) ** 2).sum(-1).mean()) / d_seed
                own_phase = manifold(own_params, gen.with_b)
                ident_own.append(dist(_positions(gen.generate(emb, n, sd, own_phase, **rel(own_phase)), data)))
                ident.append(dist(pb if not own else _positions(gen.generate(
                    emb, n, sd, manifold(gen.extract(feats), gen.with_b)), data)))
            ext_base = gen.extract(base)
            hz = CM.dominant_frequency(pb, key, skel, relative_to_root=True)
            for c in COMMANDS:
                if c[0] != key:
                    continue
                _, kind, val = c
                e = {"part": key, "kind": kind, "value": val, "channel": None, "start": None, "end": None,
                     "blend": 0}
                edited = gen.generate(emb, n, sd, manifold(apply_edits(params, [e], gen.with_b), gen.with_b),
                                      **rel(base_phase))
                pe = _positions(edited, data)
                r = rows[c]
                r["amp"].append(_rel(pe, joints).std(0).sum() / max(_rel(pb, joints).std(0).sum(), 1e-9))
                he = CM.dominant_frequency(pe, key, skel, relative_to_root=True)
                r["freq"].append(he / hz if hz and np.isfinite(hz) else np.nan)
                if kind == "S" and hz and np.isfinite(hz):
                    r["lag"].append(_lag_cycles(_rel(pe, joints), _rel(pb, joints), hz, skel.fps))
                pidx = [PARTS.index(p) for p in ({"legs": ["left_low", "right_low"]}.get(key, [key]))]
                ee = gen.extract(edited)
                r["extA"].append(float(ee["A"][:, pidx].mean() / ext_base["A"][:, pidx].mean()))
                d_part = np.sqrt(((pe[:, joints] - pb[:, joints]) ** 2).sum(-1).mean())
                d_rest = np.sqrt(((pe[:, others] - pb[:, others]) ** 2).sum(-1).mean())
                r["local"].append(d_rest / max(d_part, 1e-9))
    med = lambda v: float(np.median(v)) if v else float("nan")
    out = {"identity_vs_seed": med(ident), "identity_own_vs_seed": med(ident_own), "commands": {}}
    lines = ["| part | command | amp ratio | freq ratio | lag cycles | ext A ratio | locality |",
             "|---|---|---|---|---|---|---|"]
    for c, r in rows.items():
        med = {k: (float(np.nanmedian(v)) if len(v) else float("nan")) for k, v in r.items()}
        out["commands"]["%s.%s%s%g" % (c[0], c[1], "+=" if c[1] == "S" else "*=", c[2])] = med
        lines.append("| %s | %s %s %g | %.2f | %.2f | %s | %.2f | %.2f |" % (
            c[0], c[1], "+" if c[1] == "S" else "x", c[2], med["amp"], med["freq"],
            "%.2f" % med["lag"] if c[1] == "S" else "-", med["extA"], med["local"]))
    lines.append("vs no control, as a fraction of a new seed's change: control with the test clip's phase %.2f, "
                 "with the motion's own phase (identity) %.2f" % (out["identity_vs_seed"], out["identity_own_vs_seed"]))
    if log:
        log("\n".join(lines))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--run", required=True)
    ap.add_argument("--config", default="tools/bpc_ref/configs/shipped.json")
    ap.add_argument("--cache", default="cache/motion")
    ap.add_argument("--backbone", choices=["lcm", "flow"], default="lcm")
    ap.add_argument("--controlnet", default=None, help="checkpoint (default RUN/control-BACKBONE.pt)")
    ap.add_argument("--clips", type=int, default=8)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--relative", action="store_true", help="relative control (uncontrolled + gain x the "
                    "ControlNet's change between the edited and the clip's own phase)")
    ap.add_argument("--gain", type=float, default=1.0)
    ap.add_argument("--own", action="store_true", help="edit the uncontrolled motion's own phase and measure "
                    "against the uncontrolled motion (what `bpc generate --edit` does)")
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    torch.set_num_threads(a.threads)
    from .train import MotionData
    gen = RunGenerator(a.run, a.config, a.backbone, a.controlnet)
    out = run_probe(gen, MotionData(a.cache, "test"), a.clips, relative=a.relative, gain=a.gain, own=a.own)
    if a.json:
        json.dump(out, open(a.json, "w"), indent=1)


if __name__ == "__main__":
    main()
