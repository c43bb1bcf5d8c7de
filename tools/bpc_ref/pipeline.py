"""Reference generation pipeline on an exported model directory (data/model): the numbers the C++ library
must reproduce.

Noise convention (shared with C++): rng = Rng(seed); z_T = rng.normal(n * latent_dim) reshaped
[n, latent_dim] with n = the VAE's token count for the requested frames (n_latent unless the VAE's
frames_per_token is set); each LCM re-noising then draws the next n * latent_dim normals.

    PYTHONPATH=tools /usr/bin/python3 -m bpc_ref.pipeline --text "a person walks forward" --frames 120 --seed 7 \
        [--sampler lcm|ddim|flow] [--png out.png]
"""
import argparse
import json
import os

import numpy as np
import torch

from .models import MotionVAE, TextEncoder, Vocabulary, Denoiser, PhaseControlNet, tokenize
from .phase import PhaseExtractor, manifold, apply_edits, parse_edit
from .rng import Rng
from .schedule import DDPMSchedule, ddim_sample, lcm_sample, flow_sample


def _load(module, path, extra=()):
    arrays = dict(np.load(path))
    out = {k: torch.from_numpy(arrays.pop(k)) for k in list(extra)}
    module.load_state_dict({k: torch.from_numpy(v) for k, v in arrays.items()})
    module.eval()
    return out


def inpaint_weights(n: int, ramp: int):
    """Weight of the known latent in each of a window's n known tokens after sampling: min(1, (n - i) / (ramp + 1))
    for token i, so the last `ramp` known tokens blend into the sampler's own (C++: pipeline.cpp, Inpaint)."""
    return [min(1.0, (n - i) / (ramp + 1.0)) for i in range(n)]


class Model:
    """All components of an exported model, in float64 when double=True (golden references)."""

    def __init__(self, model_dir="data/model", double=False):
        self.dir = model_dir
        self.meta = json.load(open(os.path.join(model_dir, "model.json")))
        comps = self.meta["components"]
        dt = torch.float64 if double else torch.float32
        self.dtype = dt

        def path(name):
            return os.path.join(model_dir, comps[name]["file"])

        self.vae = MotionVAE(comps["vae"]["config"])
        st = _load(self.vae, path("vae"), ("latent_mean", "latent_std"))
        self.latent_mean, self.latent_std = st["latent_mean"].to(dt), st["latent_std"].to(dt)
        self.text = TextEncoder(comps["text_encoder"]["config"])
        _load(self.text, path("text_encoder"))
        self.vocab = Vocabulary([])
        self.vocab.words = self.meta["vocabulary"]
        self.vocab.index = {w: i for i, w in enumerate(self.vocab.words)}
        # words outside the vocabulary -> vocabulary words (tools/bpc_ref/wordmap.py; optional)
        self.word_map = {}
        if os.path.exists(os.path.join(model_dir, "word_map.json")):
            with open(os.path.join(model_dir, "word_map.json")) as f:
                self.word_map = json.load(f)["map"]
        self.denoisers = {}
        for kind in ("ddpm", "lcm", "flow"):
            name = "denoiser_" + kind
            if name in comps:
                d = Denoiser(comps[name]["config"])
                _load(d, path(name))
                self.denoisers[kind] = d.to(dt)
        # autoguidance's weaker flow backbone (optional; sampling.flow_autoguidance)
        self.flow_guide = None
        if "denoiser_flow_guide" in comps:
            g = Denoiser(comps["denoiser_flow_guide"]["config"])
            _load(g, path("denoiser_flow_guide"))
            self.flow_guide = g.to(dt)
        self.controlnets = {}
        for kind in ("lcm", "flow"):
            name = "controlnet_" + kind
            if name in comps:
                c = PhaseControlNet(comps[name]["config"])
                _load(c, path(name))
                self.controlnets[kind] = c.to(dt)
        self.extractor = None
        if "phase_extractor" in comps:
            self.extractor = PhaseExtractor(comps["phase_extractor"]["config"])
            _load(self.extractor, path("phase_extractor"))
            self.extractor.to(dt)
        self.vae.to(dt)
        self.text.to(dt)
        stats = np.load(os.path.join(model_dir, self.meta["motion_stats"]["file"]))
        self.mean = torch.from_numpy(stats["mean"]).to(dt)
        self.std = torch.from_numpy(stats["std"]).to(dt)
        self.schedule = DDPMSchedule(self.meta["schedule"]["num_train_steps"], self.meta["schedule"]["beta_start"],
                                     self.meta["schedule"]["beta_end"])

    @torch.no_grad()
    def embed(self, text):
        tcfg = self.meta["components"]["text_encoder"]["config"]
        ids, unknown = self.vocab.encode(text, tcfg["max_words"], self.word_map)
        for w in tokenize(text):
            if w not in self.vocab.index and w in self.word_map:
                print("mapped %s -> %s" % (w, self.word_map[w]))
        if all(i == Vocabulary.UNK for i in ids):
            raise ValueError("text %r: no word is known to the model (unknown: %s)" % (text, ", ".join(unknown)))
        if unknown:
            print("warning: unknown words ignored as <unk>: %s" % ", ".join(unknown))
        ids = torch.tensor([ids])
        return self.text(ids, torch.ones_like(ids, dtype=torch.bool))[0]

    @torch.no_grad()
    def extract_phase(self, feats_norm):
        """feats_norm [T, nfeats] -> dict A, F, S, B [T, 5, K]."""
        p = self.extractor.extract(feats_norm[None].to(self.dtype))
        return {k: v[0] for k, v in p.items()}

    @torch.no_grad()
    def generate(self, emb, n_frames, seed, sampler="lcm", steps=None, guidance=None, phase=None, strength=None,
                 late=None, autoguidance=None):
        """emb [text_dim]; phase: manifold [n_frames, D] or None; late: flow's (late guidance, late t) or None (the
        model's sampling.flow_late_guidance / flow_late_t); autoguidance: flow's weight or None (the model's
        sampling.flow_autoguidance; 0 = CFG). Returns normalised features [T, nfeats]."""
        n = self.vae.tokens_for(n_frames)
        control = None
        if phase is not None:
            if phase.shape[0] != n_frames:
                raise ValueError("control phase has %d frames, generating %d" % (phase.shape[0], n_frames))
            control = self.control_embedding(sampler, phase)
        z = self.sample_latent(emb, n, Rng(seed), sampler, steps, guidance, control, strength, late=late,
                               autoguidance=autoguidance)
        z = z * self.latent_std[:n] + self.latent_mean[:n]
        return self.vae.decode(z, n_frames)[0]

    def control_embedding(self, sampler, phase):
        """The Phase ControlNet's control embedding of manifold `phase` [T, D] for `sampler`."""
        kind = {"ddim": "ddpm"}.get(sampler, sampler)
        if kind not in self.controlnets:
            raise ValueError("the model has no Phase ControlNet for the %s sampler" % sampler)
        cn = self.controlnets[kind]
        return cn.control_embedding(phase.to(self.dtype)[None], torch.tensor([phase.shape[0]]))

    @torch.no_grad()
    def sample_latent(self, emb, n, rng, sampler="lcm", steps=None, guidance=None, control=None, strength=None,
                      inpaint=None, late=None, inpaint_ramp=0, autoguidance=None):
        """One sampler run: z_T = rng.normal(n * latent_dim) [1, n, ld] (then LCM's re-noisings from the same rng)
        -> the normalised latent [1, n, ld]. control: from control_embedding (or None). inpaint = known [k, ld]
        (normalised latent): rows [0, k) of every denoiser input are `known` noised to the call's level with
        eps = z_T's rows [0, k) (DDPM: sqrt(abar_t) known + sqrt(1 - abar_t) eps; flow: (1 - t) known + t eps),
        and after the last step row i becomes w_i known + (1 - w_i) (the sampler's own row), w_i =
        inpaint_weights(k, inpaint_ramp)[i] (the windowed generation's latent inpainting; ramp 0: `known`).
        autoguidance (flow; None = the model's sampling.flow_autoguidance, 0 = CFG): every step's velocity is
        g + w (c - g), c the backbone's conditional prediction (with the ControlNet when controlled) and g the
        guide backbone's (denoiser_flow_guide, no ControlNet) on the same text; no unconditional call."""
        s = self.meta["sampling"]
        ld = self.vae.cfg["latent_dim"]
        z = torch.from_numpy(rng.normal(n * ld)).to(self.dtype).reshape(1, n, ld)
        emb = emb.to(self.dtype)[None]
        zero = torch.zeros_like(emb)
        strength = s["control_strength"] if strength is None else strength
        kind = {"ddim": "ddpm"}.get(sampler, sampler)
        den = self.denoisers[kind]
        cn = self.controlnets[kind] if control is not None else None
        if inpaint is not None:
            known = inpaint.to(self.dtype)
            k = known.shape[0]
            eps = z[0, :k].clone()

        def predict(zz, tval, text_emb, w=None, level=None, net=None):
            if inpaint is not None and k > 0:  # level: t of the noise level (DDPM timestep, or flow t in [0, 1])
                if sampler == "flow":
                    a, b = 1.0 - level, level
                else:
                    ab = self.schedule.abar(int(round(level))).item()
                    a, b = ab ** 0.5, (1.0 - ab) ** 0.5
                zz = zz.clone()
                zz[0, :k] = a * known + b * eps
            tt = torch.tensor([float(tval)], dtype=self.dtype)
            wt = None if w is None else torch.tensor([float(w)], dtype=self.dtype)
            if net is not None:  # the autoguidance guide: no ControlNet
                return net(zz, tt, text_emb, guidance=wt)
            res = None if cn is None else cn(zz, tt, text_emb, control, guidance=wt, strength=strength)
            return den(zz, tt, text_emb, guidance=wt, residuals=res)

        if sampler == "lcm":
            steps = steps or s["lcm_steps"]
            w = s["lcm_guidance"] if guidance is None else guidance
            ts = self.meta["schedule"]["lcm_timesteps"][str(steps)]
            noises = [torch.from_numpy(rng.normal(n * ld)).to(self.dtype).reshape(1, n, ld) for _ in ts[1:]]
            z = lcm_sample(lambda zz, t: predict(zz, t, emb, w, level=t), z, self.schedule, ts, noises)
        elif sampler == "ddim":
            g = s["ddim_guidance"] if guidance is None else guidance
            z = ddim_sample(lambda zz, t, c: predict(zz, t, emb if c else zero, level=t), z, self.schedule,
                            steps or s["ddim_steps"], g)
        elif sampler == "flow":
            scale = self.meta["schedule"]["flow_time_scale"]
            ag = s.get("flow_autoguidance", 0.0) if autoguidance is None else autoguidance
            if ag > 0:
                if self.flow_guide is None:
                    raise ValueError("autoguidance %g: the model has no guide backbone (denoiser_flow_guide)" % ag)
                if guidance is not None or late is not None:
                    raise ValueError("autoguidance %g replaces classifier-free guidance: give autoguidance=0 to use "
                                     "guidance or late guidance" % ag)
                # the sampler's u + s (c - u) with u = the guide's conditional prediction: g + w (c - g)
                z = flow_sample(lambda zz, t, c: predict(zz, scale * t, emb, level=t,
                                                         net=None if c else self.flow_guide), z,
                                steps or s["flow_steps"], ag)
            else:
                g = s["flow_guidance"] if guidance is None else guidance
                lg, lt = late if late is not None else (s.get("flow_late_guidance", 1.0), s.get("flow_late_t", 0.0))
                z = flow_sample(lambda zz, t, c: predict(zz, scale * t, emb if c else zero, level=t), z,
                                steps or s["flow_steps"], g, late_guidance=lg, late_t=lt)
        else:
            raise ValueError("unknown sampler %r (lcm, ddim, flow)" % sampler)
        if inpaint is not None and k > 0:
            z = z.clone()
            wk = torch.tensor(inpaint_weights(k, inpaint_ramp), dtype=self.dtype)[:, None]
            z[0, :k] = wk * known + (1.0 - wk) * z[0, :k]
        return z

    def denormalise(self, feats_norm):
        return feats_norm * self.std + self.mean

    def normalise(self, feats):
        return (feats - self.mean) / self.std


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", default="data/model")
    ap.add_argument("--text", required=True)
    ap.add_argument("--frames", type=int, default=120)
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--sampler", default="lcm")
    ap.add_argument("--edit", action="append", default=[])
    ap.add_argument("--png", default=None)
    args = ap.parse_args(argv)
    torch.set_num_threads(2)
    m = Model(args.model)
    emb = m.embed(args.text)
    x = m.generate(emb, args.frames, args.seed, args.sampler)
    if args.edit:
        with_b = m.extractor.cfg["with_offset"]
        p = apply_edits(m.extract_phase(x), [parse_edit(e) for e in args.edit], with_b)
        x = m.generate(emb, args.frames, args.seed, args.sampler, phase=manifold(p, with_b))
    from .features import recover_from_ric
    pos = recover_from_ric(m.denormalise(x).float())
    if args.png:
        from .render import render_strip
        from .skeleton import load_skeleton
        render_strip(np.asarray(pos), load_skeleton().parents, args.png, title=args.text)
    print("generated %d frames" % x.shape[0])


if __name__ == "__main__":
    main()
