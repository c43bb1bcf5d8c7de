"""End-to-end golden files for tests/test_pipeline.cpp, the C API test, the CLI tests and the C example.

1. Builds data/test_model: a TINY exported model (export.py format: model.json with components {name: {file,
   sha256, config, parameters, tensors}}, vocabulary, schedule, sampling defaults, motion_stats.npz,
   skeleton.json) from bpc_ref.models with random float32-representable weights (every parameter random, the
   ControlNet's zero-initialised projections included, so control has an effect). Sizes: d_model 16, 3 layers, ff 16 (VAE 32), PAE hidden 2,
   latent 4 x 8, 257 features (the real skeleton's), phase window 41, max_frames 64.
2. Runs tools/bpc_ref/pipeline.Model(double=True) on it and writes data/golden/e2e_*.npz (float64 outputs):
     e2e_embed     text embeddings (a known text, mixed case, one with an unknown word)
     e2e_samplers  normalised features of each sampler from the same seed (lcm 1 / 2 / 4 steps, and lcm 2 steps
                   with w = 3, the model defaults: ddim 4 steps CFG 2.5, flow 4 steps CFG 2.0, and flow with late guidance 5 for t <= 0.5) + joint positions of lcm1
     e2e_control   Phase ControlNet on a given manifold: lcm 2 steps strength 1, flow 3 steps strength 0.5
     e2e_phase     the edit round trip: generate -> extract_phase -> apply_edits -> manifold -> generate
     e2e_fpt       the time-invariant latent layout on the same weights: a copy of the model whose model.json
                   sets vae time_aligned + frames_per_token 16 (n_latent 4 = ceil(64 / 16)) and the ControlNets'
                   phase_encoder frames_per_token 16 (fpt_model_json); lcm 2 steps at 8 frames (1 token), flow 3
                   steps + control strength 0.5 at 17 (2 tokens), ddim default at 33 (3 tokens)
     e2e_autoguidance  flow with autoguidance (sampling.flow_autoguidance / GenerateParams::autoguidance) on the
                   test model with its DDPM backbone as the guide (the C++ test lists denoiser_ddpm's file as
                   denoiser_flow_guide in a copy of model.json): default steps w 3, and 3 steps w 2 with control
     e2e_windowed  windowed generations on that fpt model (bpc_ref.windowed; goldens_windowed): a long motion, a
                   timeline, DDIM, a continuation of a prefix, a prefix continued by a timeline, with their plans

    PYTHONPATH=tools /usr/bin/python3 -m bpc_ref.golden_e2e [--model-out data/test_model] [--golden-out data/golden]
        [--only-fpt]   (e2e_fpt.npz and e2e_windowed.npz alone, from the existing data/test_model)
        [--only-autoguidance]   (e2e_autoguidance.npz alone, from the existing data/test_model)
"""
import argparse
import json
import os
import shutil
import tempfile

import numpy as np
import torch

from .export import FORMAT_VERSION, save_npz, sha256
from .golden import generator, randomize_, f32, f64
from .models import MotionVAE, TextEncoder, Vocabulary, Denoiser, PhaseControlNet
from .phase import PhaseExtractor, PARTS, apply_edits, manifold, parse_edit, part_feature_indices
from .schedule import LCM_TIMESTEPS

ROOT = os.path.join(os.path.dirname(__file__), "..", "..")
WORDS = ["a", "person", "waves", "with", "the", "right", "left", "hand", "arm", "walks", "forward", "slowly",
         "kicks", "runs", "jumps", "turns", "around", "dances", "happily", "and", "leg", "steps", "back"]
TEXTS = ["a person waves with the right hand", "A Person WALKS forward, slowly!", "a person moonwalks around"]

N_LATENT, LATENT_DIM, TEXT_DIM, NFEATS, MAX_FRAMES = 4, 8, 16, 257, 64
VAE = {"nfeats": NFEATS, "d_model": 16, "n_heads": 2, "ff_size": 32, "n_layers": 3, "n_latent": N_LATENT,
       "latent_dim": LATENT_DIM, "max_frames": MAX_FRAMES}
TEXT = {"d_model": 16, "n_heads": 2, "ff_size": 16, "n_layers": 3, "max_words": 12, "text_dim": TEXT_DIM}
DEN = {"d_model": 16, "n_heads": 2, "ff_size": 16, "n_layers": 3, "time_dim": 16, "guidance_dim": 0,
       "n_latent": N_LATENT, "latent_dim": LATENT_DIM, "text_dim": TEXT_DIM}
PHASE_ENC = {"phase_dim": 20, "channels": [8, 8], "kernel": 3, "n_latent": N_LATENT, "latent_dim": LATENT_DIM}
SAMPLING = {"ddim_steps": 4, "ddim_guidance": 2.5, "lcm_steps": 1, "lcm_guidance": 7.5, "flow_steps": 4,
            "flow_guidance": 2.0, "control_strength": 1.0}


def build_model(out):
    """Writes the tiny random model directory `out` in the export.py format."""
    skel_path = os.path.join(ROOT, "data", "skeleton.json")
    skel = json.load(open(skel_path))
    assert skel["feature_dim"] == NFEATS
    g = generator("e2e_model")
    vocab = Vocabulary(WORDS)
    comps = {}
    vae = randomize_(MotionVAE(VAE), g)
    vstate = dict(vae.state_dict())
    vstate["latent_mean"] = 0.3 * torch.randn(N_LATENT, LATENT_DIM, generator=g)
    vstate["latent_std"] = 0.5 + 0.2 * torch.rand(N_LATENT, LATENT_DIM, generator=g)
    comps["vae"] = (vstate, VAE)
    tcfg = dict(TEXT, vocab_size=len(vocab.words))
    comps["text_encoder"] = (randomize_(TextEncoder(tcfg), g).state_dict(), tcfg)
    comps["denoiser_ddpm"] = (randomize_(Denoiser(DEN), g).state_dict(), DEN)
    lcm_cfg = dict(DEN, guidance_dim=16)
    comps["denoiser_lcm"] = (randomize_(Denoiser(lcm_cfg), g).state_dict(), lcm_cfg)
    comps["denoiser_flow"] = (randomize_(Denoiser(DEN), g).state_dict(), DEN)
    pcfg = {"parts": part_feature_indices(skel), "with_offset": False,
            "pae": {"hidden": 2, "channels": 2, "window": 41, "fps": 20}}
    comps["phase_extractor"] = (randomize_(PhaseExtractor(pcfg), g).state_dict(), pcfg)
    for kind, dcfg in (("lcm", lcm_cfg), ("flow", DEN)):
        ccfg = {"denoiser": dcfg, "cond_hidden": 16, "phase_encoder": PHASE_ENC}
        comps["controlnet_" + kind] = (randomize_(PhaseControlNet(ccfg), g).state_dict(), ccfg)

    if os.path.isdir(out):
        shutil.rmtree(out)
    os.makedirs(out)
    manifest = {"name": "bpc-test-tiny", "format_version": FORMAT_VERSION, "fps": 20,
                "licence": "test model with random weights (no data)", "skeleton": "skeleton.json",
                "vocabulary": vocab.words, "unconditional_text": "zeros",
                "schedule": {"num_train_steps": 1000, "beta_start": 0.00085, "beta_end": 0.012,
                             "beta_schedule": "scaled_linear", "ddim_steps_offset": 1,
                             "lcm_timesteps": {str(k): v for k, v in LCM_TIMESTEPS.items()},
                             "lcm_sigma_data": 0.5, "lcm_timestep_scaling": 10.0, "flow_time_scale": 1000.0},
                "sampling": SAMPLING, "components": {}}
    stats = os.path.join(out, "motion_stats.npz")
    mean = (0.3 * torch.randn(NFEATS, generator=g)).float().numpy()
    std = (0.5 + 0.5 * torch.rand(NFEATS, generator=g)).float().numpy()
    np.savez_compressed(stats, mean=mean, std=std)
    manifest["motion_stats"] = {"file": "motion_stats.npz", "sha256": sha256(stats)}
    for name, (state, ccfg) in comps.items():
        path = os.path.join(out, name + ".npz")
        n = save_npz(path, state)
        manifest["components"][name] = {"file": name + ".npz", "sha256": sha256(path), "config": ccfg,
                                         "parameters": int(n), "tensors": len(state)}
    shutil.copy(skel_path, os.path.join(out, "skeleton.json"))
    with open(os.path.join(out, "model.json"), "w") as f:
        json.dump(manifest, f, indent=1)
    size = sum(os.path.getsize(os.path.join(out, f)) for f in os.listdir(out))
    print("wrote %s: %d components, %.1f KB" % (out, len(comps), size / 1e3))


def params_arrays(prefix, p):
    """A F S B [T, 5, K] -> [T, 5 K] float64 (column part * K + k, the C++ layout)."""
    return {"out.%s%s" % (prefix, k): f64(v.reshape(v.shape[0], -1)) for k, v in p.items()}


def goldens(model_dir, out_dir):
    from .pipeline import Model
    from .features import recover_from_ric
    m = Model(model_dir, double=True)
    g = generator("e2e_inputs")
    files = {}

    files["e2e_embed"] = {"out.emb.%d" % i: f64(m.embed(t)) for i, t in enumerate(TEXTS)}

    emb = m.embed(TEXTS[0])
    T = 8
    s = {}
    for steps in (1, 2, 4):
        s["out.lcm%d" % steps] = f64(m.generate(emb, T, 7, "lcm", steps=steps))
    s["out.lcm2_w3"] = f64(m.generate(emb, T, 7, "lcm", steps=2, guidance=3.0))
    s["out.ddim_default"] = f64(m.generate(emb, T, 7, "ddim"))
    s["out.flow_default"] = f64(m.generate(emb, T, 7, "flow"))
    s["out.flow_late"] = f64(m.generate(emb, T, 7, "flow", late=(5.0, 0.5)))  # the last 2 of 4 steps at CFG 5
    s["out.lcm1_positions"] = f64(recover_from_ric(m.denormalise(torch.from_numpy(s["out.lcm1"]))).reshape(T, -1))
    files["e2e_samplers"] = s

    phase = (torch.randn(T, PHASE_ENC["phase_dim"], generator=g, dtype=torch.float32)).double()
    c = {"in.phase": f32(phase)}
    c["out.lcm2"] = f64(m.generate(emb, T, 7, "lcm", steps=2, phase=phase, strength=1.0))
    c["out.flow3_s05"] = f64(m.generate(emb, T, 7, "flow", steps=3, guidance=2.0, phase=phase, strength=0.5))
    files["e2e_control"] = c

    T2 = 16
    edits = ["right_arm.A*=1.5", "legs.F*=0.5", "right_arm.S+=0.125"]
    x = m.generate(emb, T2, 11, "lcm", steps=2)
    p = m.extract_phase(x)
    p2 = apply_edits(p, [parse_edit(e) for e in edits])
    man = manifold(p2)
    x2 = m.generate(emb, T2, 11, "lcm", steps=2, phase=man)
    ph = {"out.x": f64(x), "out.manifold": f64(man), "out.x2": f64(x2),
          "in.edits": np.frombuffer("\n".join(edits).encode(), dtype=np.uint8).astype(np.int64)}
    ph.update(params_arrays("", p))
    ph.update(params_arrays("edited_", p2))
    files["e2e_phase"] = ph

    os.makedirs(out_dir, exist_ok=True)
    total = 0
    for name, arrays in files.items():
        path = os.path.join(out_dir, name + ".npz")
        np.savez_compressed(path, **arrays)
        total += os.path.getsize(path)
        print("wrote %s (%.1f KB)" % (path, os.path.getsize(path) / 1e3))
    print("e2e golden total %.1f KB" % (total / 1e3))


def goldens_autoguidance(model_dir, out_dir):
    """e2e_autoguidance.npz (module docstring): the DDPM backbone stands in for the weaker guide; only its
    shape matters to the test, and it differs from the flow backbone, so g + w (c - g) is not c."""
    from .pipeline import Model
    m = Model(model_dir, double=True)
    m.flow_guide = m.denoisers["ddpm"]
    emb = m.embed(TEXTS[0])
    T = 8
    phase = (torch.randn(T, PHASE_ENC["phase_dim"], generator=generator("e2e_autoguidance"),
                         dtype=torch.float32)).double()
    a = {"in.phase": f32(phase),
         "out.flow_ag3": f64(m.generate(emb, T, 7, "flow", autoguidance=3.0)),
         "out.flow3_ag2_control": f64(m.generate(emb, T, 7, "flow", steps=3, phase=phase, strength=0.5,
                                                 autoguidance=2.0))}
    os.makedirs(out_dir, exist_ok=True)
    path = os.path.join(out_dir, "e2e_autoguidance.npz")
    np.savez_compressed(path, **a)
    print("wrote %s (%.1f KB)" % (path, os.path.getsize(path) / 1e3))


FPT = 16  # frames per latent token of the e2e_fpt variant: MAX_FRAMES / FPT = N_LATENT


def fpt_model_json(meta):
    """The test model's model.json turned into the time-invariant layout (same tensors, same files). The C++ test
    (tests/test_pipeline.cpp, FramesPerToken*) makes the same edit."""
    meta = json.loads(json.dumps(meta))
    meta["components"]["vae"]["config"].update(time_aligned=True, frames_per_token=FPT)
    for name in ("controlnet_lcm", "controlnet_flow"):
        meta["components"][name]["config"]["phase_encoder"]["frames_per_token"] = FPT
    return meta


def goldens_fpt(model_dir, out_dir):
    from .pipeline import Model
    with tempfile.TemporaryDirectory() as tmp:
        d = os.path.join(tmp, "model")
        shutil.copytree(model_dir, d)
        with open(os.path.join(model_dir, "model.json")) as f:
            meta = fpt_model_json(json.load(f))
        with open(os.path.join(d, "model.json"), "w") as f:
            json.dump(meta, f, indent=1)
        m = Model(d, double=True)
        assert m.vae.tokens_for(8) == 1 and m.vae.tokens_for(17) == 2 and m.vae.tokens_for(33) == 3
        g = generator("e2e_fpt")
        emb = m.embed(TEXTS[0])
        phase = (torch.randn(17, PHASE_ENC["phase_dim"], generator=g, dtype=torch.float32)).double()
        arrays = {"in.frames_per_token": np.int64(FPT), "in.phase": f32(phase),
                  "out.lcm2_8": f64(m.generate(emb, 8, 7, "lcm", steps=2)),
                  "out.ddim_33": f64(m.generate(emb, 33, 5, "ddim")),
                  "out.flow3_s05_17": f64(m.generate(emb, 17, 7, "flow", steps=3, guidance=2.0, phase=phase,
                                                     strength=0.5))}
        goldens_windowed(m, out_dir)
    os.makedirs(out_dir, exist_ok=True)
    path = os.path.join(out_dir, "e2e_fpt.npz")
    np.savez_compressed(path, **arrays)
    print("wrote %s (%.1f KB)" % (path, os.path.getsize(path) / 1e3))


WINDOWED_COLUMN_STEP = 8


def _plan_array(plan):
    return np.array([[w.start, w.frames, w.overlap, w.inpainted, w.segment] for w in plan], dtype=np.int64)


def goldens_windowed(m, out_dir):
    """e2e_windowed.npz: windowed generations (bpc_ref.windowed) on the fpt model `m` (64-frame windows of 16-frame
    tokens): one text over 150 frames (LCM 2 steps), a 3-segment timeline (flow 3 steps, guidance 2), DDIM 10
    steps over 100 frames, a continuation of a 70-frame prefix (LCM 1 step), the same prefix continued by a
    2-segment timeline and one text with an inpaint ramp of 1 token (flow 3 steps); each with its window plan [start, frames, overlap, inpainted, segment]. The outputs keep
    every frame and every WINDOWED_COLUMN_STEP-th feature column (in.columns), to keep the file small."""
    from .windowed import generate_windowed
    embs = [m.embed(t) for t in TEXTS]
    cols = np.arange(0, m.mean.shape[0], WINDOWED_COLUMN_STEP)
    arrays = {"in.columns": cols.astype(np.int64)}

    def case(name, **kw):
        x, plan = generate_windowed(m, **kw)
        arrays["out." + name] = f64(x[:, cols])
        arrays["plan." + name] = _plan_array(plan)
        return x

    one = case("lcm2_150", embs=embs[:1], n_frames=150, seed=5, sampler="lcm", steps=2)
    case("flow3_timeline_200", embs=embs, n_frames=200, seed=3, sampler="flow", steps=3, guidance=2.0,
         starts=[0, 70, 130])
    case("ddim10_100", embs=embs[1:2], n_frames=100, seed=9, sampler="ddim", steps=10)
    prefix = m.denormalise(one[:70]).float()  # float32, as a caller passes it
    arrays["in.prefix"] = f32(prefix)
    case("lcm1_prefix_150", embs=embs[1:2], n_frames=150, seed=11, sampler="lcm", steps=1, prefix=prefix.double())
    case("lcm1_prefix_timeline_150", embs=embs[1:], n_frames=150, seed=11, sampler="lcm", steps=1,
         prefix=prefix.double(), starts=[0, 100])
    case("flow3_ramp1_150", embs=embs[:1], n_frames=150, seed=4, sampler="flow", steps=3, guidance=2.0, inpaint_ramp=1)
    path = os.path.join(out_dir, "e2e_windowed.npz")
    np.savez_compressed(path, **arrays)
    print("wrote %s (%.1f KB)" % (path, os.path.getsize(path) / 1e3))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model-out", default=os.path.join(ROOT, "data", "test_model"))
    ap.add_argument("--golden-out", default=os.path.join(ROOT, "data", "golden"))
    ap.add_argument("--skip-model", action="store_true", help="reuse the existing model directory")
    ap.add_argument("--only-fpt", action="store_true", help="write e2e_fpt.npz only (reuses the model directory)")
    ap.add_argument("--only-autoguidance", action="store_true",
                    help="write e2e_autoguidance.npz only (reuses the model directory)")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    if args.only_autoguidance:
        goldens_autoguidance(args.model_out, args.golden_out)
        return
    if not args.only_fpt:
        if not args.skip_model:
            build_model(args.model_out)
        goldens(args.model_out, args.golden_out)
        goldens_autoguidance(args.model_out, args.golden_out)
    goldens_fpt(args.model_out, args.golden_out)


if __name__ == "__main__":
    main()
