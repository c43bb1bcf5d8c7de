"""Model-level golden cases for tests/test_models.cpp: tiny random models built from bpc_ref.models with a
fixed seed (every parameter random, the zero-initialised ControlNet layers included: "trained-like"),
float32-representable weights and inputs, float64 reference outputs.

Registered into bpc_ref.golden (EXTRA_MODULES); regenerate with
    PYTHONPATH=tools /usr/bin/python3 -m bpc_ref.golden --only model_vae model_vae_aligned model_text model_tokenize \
        model_denoiser model_controlnet model_phase_extractor model_vae_fpt model_controlnet_fpt \
        model_phase_extractor_nonorm

Each file stores the component's config as JSON text in the int64 array "in.config_json" (UTF-8 bytes), so
the C++ test builds the component from exactly the config the reference used. Sizes are tiny (d 16, 3 layers)
to keep data/golden small; the phase extractor uses the shipped window (41) with few channels.
"""
import json
import math
import os

import numpy as np
import torch

from bpc_ref.golden import case, generator, randn, randomize_, weights, f32, f64
from bpc_ref.models import MotionVAE, TextEncoder, Vocabulary, Denoiser, PhaseControlNet, tokenize
from bpc_ref.phase import PhaseExtractor, PARTS


def config_array(cfg):
    return np.frombuffer(json.dumps(cfg, sort_keys=True).encode(), dtype=np.uint8).astype(np.int64)


VAE_CFG = {"nfeats": 10, "d_model": 16, "n_heads": 2, "ff_size": 32, "n_layers": 3, "n_latent": 2,
           "latent_dim": 4, "max_frames": 12}
TEXT_CFG = {"vocab_size": 12, "d_model": 16, "n_heads": 2, "ff_size": 32, "n_layers": 3, "max_words": 6,
            "text_dim": 12}
DEN_CFG = {"n_latent": 4, "latent_dim": 8, "d_model": 16, "n_heads": 2, "ff_size": 32, "n_layers": 3,
           "text_dim": 12, "time_dim": 16, "guidance_dim": 0}
PE_CFG = {"phase_dim": 20, "channels": [8, 6], "kernel": 3, "n_latent": 4, "latent_dim": 8}
PAE_PARTS = {"left_up": [0, 1, 2], "right_up": [3, 4, 5, 6], "left_low": [7, 8, 9], "right_low": [10, 11, 12],
             "trunk": [19, 13, 2, 15]}
PAE_CFG = {"parts": PAE_PARTS, "with_offset": False, "pae": {"hidden": 4, "channels": 2, "window": 41, "fps": 20}}
VOCAB_WORDS = ["a", "person", "walks", "forward", "waves", "arm", "the", "slowly", "kicks", "jumps"]


def _vae_case(name, cfg):
    g = generator(name)
    vae = randomize_(MotionVAE(cfg), g)
    n, ld = cfg["n_latent"], cfg["latent_dim"]
    x = randn(g, 1, 9, cfg["nfeats"])
    mu, logvar = vae.encode(x)
    x_max = randn(g, 1, cfg["max_frames"], cfg["nfeats"])
    mu_max, _ = vae.encode(x_max)
    z = randn(g, 1, n, ld)
    out = {**weights(vae), "in.config_json": config_array(cfg), "in.x": f32(x[0]), "in.x_max": f32(x_max[0]),
           "in.z": f32(z[0]), "out.mu": f64(mu[0]), "out.logvar": f64(logvar[0]), "out.mu_max": f64(mu_max[0]),
           "out.decoded": f64(vae.decode(z, 7)[0]),
           "out.decoded_max": f64(vae.decode(z, cfg["max_frames"])[0]),
           "out.decoded_1": f64(vae.decode(z, 1)[0])}
    out["w.latent_mean"] = f32(randn(g, n, ld, scale=0.3))
    out["w.latent_std"] = f32(randn(g, n, ld, scale=0.1).abs() + 0.5)
    return out


@case("model_vae")
def _vae():
    return _vae_case("model_vae", VAE_CFG)


@case("model_vae_aligned")
def _vae_aligned():
    """The time-aligned latent layout (window-pooled distribution tokens, interpolated frame queries)."""
    return _vae_case("model_vae_aligned", dict(VAE_CFG, time_aligned=True))


VAE_FPT_CFG = {"nfeats": 10, "d_model": 8, "n_heads": 2, "ff_size": 16, "n_layers": 3, "latent_dim": 4,
               "max_frames": 12, "time_aligned": True, "frames_per_token": 4, "n_latent": 3}


@case("model_vae_fpt")
def _vae_fpt():
    """The time-invariant layout (frames_per_token 4, max_frames 12, so n_latent 3): encode at 5 frames (2 tokens)
    and 12 (3 tokens), decode 1 frame (1 token), 7 (2) and 12 (3). Latent statistics with identical rows."""
    g = generator("model_vae_fpt")
    cfg = VAE_FPT_CFG
    vae = randomize_(MotionVAE(cfg), g)
    ld = cfg["latent_dim"]
    out = {**weights(vae), "in.config_json": config_array(cfg)}
    for name, t in (("x", 5), ("x_max", 12)):
        x = randn(g, 1, t, cfg["nfeats"])
        mu, logvar = vae.encode(x)
        assert mu.shape[1] == vae.tokens_for(t)
        out["in." + name] = f32(x[0])
        out["out.mu" + name[1:]] = f64(mu[0])
        out["out.logvar" + name[1:]] = f64(logvar[0])
    for t in (1, 7, 12):
        z = randn(g, 1, vae.tokens_for(t), ld)
        out["in.z_%d" % t] = f32(z[0])
        out["out.decoded_%d" % t] = f64(vae.decode(z, t)[0])
    out["w.latent_mean"] = f32(randn(g, 1, ld, scale=0.3).expand(cfg["n_latent"], ld))
    out["w.latent_std"] = f32((randn(g, 1, ld, scale=0.1).abs() + 0.5).expand(cfg["n_latent"], ld))
    return out


@case("model_text")
def _text():
    g = generator("model_text")
    vocab = Vocabulary(VOCAB_WORDS)
    cfg = dict(TEXT_CFG, vocab_size=len(vocab.words))
    te = randomize_(TextEncoder(cfg), g)
    out = {**weights(te), "in.config_json": config_array(cfg)}
    texts = ["a person walks forward slowly", "jumps", "A person waves the ARM"]
    for i, t in enumerate(texts):
        ids, _ = vocab.encode(t, cfg["max_words"])
        ids_t = torch.tensor([ids])
        out["in.ids.%d" % i] = np.asarray(ids, dtype=np.int64)
        out["out.emb.%d" % i] = f64(te(ids_t, torch.ones_like(ids_t, dtype=torch.bool))[0])
    return out


@case("model_tokenize", raw=True)
def _tokenize(out_dir):
    """model_tokenize.json: the vocabulary table and Vocabulary.encode results for tricky texts."""
    vocab = Vocabulary(VOCAB_WORDS)
    texts = ["a person walks forward slowly", "A PERSON, walks-forward!!", "the person moonwalks (fast) 2x",
             "  kicks\tand\njumps  ", "don't stop", "caf\u00e9 walks", "\u212aicks", "\u0130t walks",
             "x9y z", "WAVES the arm"]
    cases = []
    for t in texts:
        ids, unknown = vocab.encode(t, 6) if len(tokenize(t)) <= 6 else (None, None)
        cases.append({"text": t, "words": tokenize(t), "ids": ids, "unknown": unknown})
    bad = ["", "   ", "123 ... !", "a a a a a a a"]
    for t in bad:
        try:
            vocab.encode(t, 6)
            raise AssertionError("expected an error for %r" % t)
        except ValueError:
            pass
    os.makedirs(out_dir, exist_ok=True)
    with open(os.path.join(out_dir, "model_tokenize.json"), "w", encoding="utf-8") as f:
        json.dump({"vocabulary": vocab.words, "max_words": 6, "cases": cases, "errors": bad}, f, indent=1,
                  ensure_ascii=False)


def _den_inputs(g, cfg):
    z = randn(g, 1, cfg["n_latent"], cfg["latent_dim"])
    text = randn(g, 1, cfg["text_dim"])
    return z, text


@case("model_denoiser")
def _denoiser():
    g = generator("model_denoiser")
    cfg = DEN_CFG
    den = randomize_(Denoiser(cfg), g)
    z, text = _den_inputs(g, cfg)
    t = torch.tensor([499.0], dtype=torch.float64)
    res = [randn(g, 1, cfg["n_latent"] + 2, cfg["d_model"], scale=0.5) for _ in range(cfg["n_layers"])]
    out = {**weights(den), "in.config_json": config_array(cfg), "in.z": f32(z[0]), "in.text": f32(text[0]),
           "in.t": np.float32(499.0), "out.eps": f64(den(z, t, text)[0]),
           "out.eps_t0": f64(den(z, torch.zeros(1, dtype=torch.float64), text)[0]),
           "out.eps_res": f64(den(z, t, text, residuals=res)[0])}
    for l, r in enumerate(res):
        out["in.residual.%d" % l] = f32(r[0])
    return out


@case("model_controlnet")
def _controlnet():
    """LCM-style ControlNet (guidance embedded) with every projection random, plus an LCM backbone with a
    random cond_proj (weights "b.*"): the guidance-embedding denoiser and the controlled prediction."""
    g = generator("model_controlnet")
    dcfg = dict(DEN_CFG, guidance_dim=10)
    cfg = {"denoiser": dcfg, "phase_encoder": PE_CFG, "cond_hidden": 16}
    cn = randomize_(PhaseControlNet(cfg), g)
    den = randomize_(Denoiser(dcfg), g)
    z, text = _den_inputs(g, dcfg)
    phase = randn(g, 1, 11, PE_CFG["phase_dim"])
    phase_short = randn(g, 1, 3, PE_CFG["phase_dim"])  # fewer frames than latent tokens: overlapping bins
    t = torch.tensor([699.0], dtype=torch.float64)
    w = torch.tensor([5.5], dtype=torch.float64)
    strength = 0.75
    control = cn.control_embedding(phase, torch.tensor([11]))
    res = cn(z, t, text, control, guidance=w, strength=strength)
    out = {**weights(cn), **weights(den, "b."), "in.config_json": config_array(cfg), "in.z": f32(z[0]),
           "in.text": f32(text[0]), "in.phase": f32(phase[0]), "in.phase_short": f32(phase_short[0]),
           "in.t": np.float32(699.0), "in.w": np.float32(5.5), "in.strength": np.float32(strength),
           "out.g": f64(cn.phase_encoder(phase, torch.tensor([11]))[0]),
           "out.control": f64(control[0]),
           "out.control_short": f64(cn.control_embedding(phase_short, torch.tensor([3]))[0]),
           "out.eps_controlled": f64(den(z, t, text, guidance=w, residuals=res)[0]),
           "out.eps_plain": f64(den(z, t, text, guidance=w)[0])}
    for l, r in enumerate(res):
        out["out.residual.%d" % l] = f64(r[0])
    return out


@case("model_controlnet_fpt")
def _controlnet_fpt():
    """frames_per_token 4 (n_latent 4 = 16 frames at most): the phase encoder pools 11 frames into 3 bins, 3 into
    1, 16 into 4; residuals of a 3-token z ([5, d]); an LCM backbone ("b.*") on 3 tokens (fewer than n_latent:
    the time / text tokens keep query_pos[n_latent], [n_latent + 1]) plain and controlled, and on 1 token."""
    g = generator("model_controlnet_fpt")
    dcfg = dict(DEN_CFG, d_model=8, ff_size=16, time_dim=8, guidance_dim=8)
    pcfg = dict(PE_CFG, channels=[6], frames_per_token=4)
    cfg = {"denoiser": dcfg, "phase_encoder": pcfg, "cond_hidden": 8}
    cn = randomize_(PhaseControlNet(cfg), g)
    den = randomize_(Denoiser(dcfg), g)
    ld = dcfg["latent_dim"]
    t = torch.tensor([699.0], dtype=torch.float64)
    w = torch.tensor([5.5], dtype=torch.float64)
    strength = 0.75
    text = randn(g, 1, dcfg["text_dim"])
    out = {**weights(cn), **weights(den, "b."), "in.config_json": config_array(cfg), "in.text": f32(text[0]),
           "in.t": np.float32(699.0), "in.w": np.float32(5.5), "in.strength": np.float32(strength)}
    for name, frames in (("phase", 11), ("phase_short", 3), ("phase_max", 16)):
        phase = randn(g, 1, frames, pcfg["phase_dim"])
        out["in." + name] = f32(phase[0])
        out["out.control" + name[5:]] = f64(cn.control_embedding(phase, torch.tensor([frames]))[0])
    phase = torch.from_numpy(out["in.phase"]).double()[None]
    out["out.g"] = f64(cn.phase_encoder(phase, torch.tensor([11]))[0])
    control = cn.control_embedding(phase, torch.tensor([11]))
    z = randn(g, 1, control.shape[1], ld)
    res = cn(z, t, text, control, guidance=w, strength=strength)
    out["in.z"] = f32(z[0])
    for l, r in enumerate(res):
        out["out.residual.%d" % l] = f64(r[0])
    out["out.eps_controlled"] = f64(den(z, t, text, guidance=w, residuals=res)[0])
    out["out.eps_plain"] = f64(den(z, t, text, guidance=w)[0])
    out["out.eps_plain_1"] = f64(den(z[:, :1], t, text, guidance=w)[0])
    return out


def _phase_extractor_case(name, cfg):
    g = generator(name)
    ext = randomize_(PhaseExtractor(cfg), g)
    if cfg.get("root_relative") is not None:
        for part in PARTS:  # root-relative input coefficients (set from data statistics in training)
            for kind in ("ref_scale_", "ref_offset_"):
                buf = getattr(ext, kind + part)
                buf.copy_(randn(g, *buf.shape).to(buf.dtype))
    nfeats = 20
    out = {**weights(ext), "in.config_json": config_array(cfg)}
    for name, t in (("", 30), ("_short", 3)):
        feats = randn(g, 1, t, nfeats)
        p = ext.extract(feats)
        out["in.feats" + name] = f32(feats[0])
        for k in "AFSB":
            out["out.%s%s" % (k, name)] = f64(p[k][0].reshape(t, -1))  # [T, 5 * K], column part * K + k
    # PAE decoder at frame 5 of the long clip, every part.
    feats = torch.from_numpy(out["in.feats"]).double()[None]
    p = ext.extract(feats)
    for i, part in enumerate(PARTS):
        pae = ext.parts[part]
        y, curves = pae.decode(*(p[k][:, 5, i] for k in "AFSB"))
        out["out.decode.%s" % part] = f64(y[0].T)         # [N, C_part]
        out["out.curves.%s" % part] = f64(curves[0].T)    # [N, K]
    return out


@case("model_phase_extractor")
def _phase_extractor():
    return _phase_extractor_case("model_phase_extractor", PAE_CFG)


@case("model_phase_extractor_rootrel")
def _phase_extractor_rootrel():
    """Root-relative input (`root_relative` features 16-18, random ref_scale_* / ref_offset_*), norm "none", window 11."""
    return _phase_extractor_case("model_phase_extractor_rootrel",
                                 dict(PAE_CFG, root_relative=[16, 17, 18],
                                      pae=dict(PAE_CFG["pae"], norm="none", window=11)))


@case("model_phase_extractor_nonorm")
def _phase_extractor_nonorm():
    """PAE norm "none" (no LayerNorm after enc_conv1 / dec_conv1, no enc_norm1 / dec_norm1 tensors); window 11."""
    return _phase_extractor_case("model_phase_extractor_nonorm",
                                 dict(PAE_CFG, pae=dict(PAE_CFG["pae"], norm="none", window=11)))
