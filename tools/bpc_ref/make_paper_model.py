"""Write a RANDOM-weight paper-size model (MotionLCM V2 sizes, for AITS speed benchmarks only) in the export
format (tools/bpc_ref/export.py: one .npz per component + model.json with sizes and checksums).

    PYTHONPATH=tools /usr/bin/python3 -m bpc_ref.make_paper_model --out build/paper_model

Sizes (paper Table 1 / MotionLCM V2; docs/performance.md):
- VAE, denoisers (DDPM, LCM, flow) and both ControlNet trunks: d_model 256, 4 heads, ff 1024, 9 skip blocks;
  latent 16 x 32 (n_latent 16, latent_dim 32); max 196 frames.
- Features: 257 (bpc's skeleton, data/skeleton.json). The paper's 263 is HumanML3D's feature layout; the
  6 missing columns change the VAE's first/last linear by < 1 % of its FLOPs.
- time_dim 768 (MotionLCM: 768-d sinusoid -> 256), guidance_dim 256 (LCM's w embedding, projected to 768).
- text_dim 768: the denoisers' text_proj takes a 768-d embedding as MotionLCM's takes CLIP's. The text encoder
  here is bpc's own small transformer with a 768-d output (the benchmarks pass an embedding; the text encoder
  is outside the AITS rows).
- Phase extractor: 5 body parts, window 41, hidden 16, K 2 (as shipped); ControlNet phase encoder convs
  [64, 64], kernel 3, cond_hidden 256.
Weights are PyTorch's default initialisation; the parts training zero-initialises (ControlNet block
projections, control MLP output, LCM cond_proj) are re-initialised at random so the ControlNet does real work.
"""
import argparse
import json
import os
import shutil

import numpy as np
import torch

from .export import FORMAT_VERSION, save_npz, sha256
from .models import MotionVAE, TextEncoder, Denoiser, PhaseControlNet
from .phase import PhaseExtractor
from .schedule import LCM_TIMESTEPS
from .phase import part_feature_indices

ROOT = os.path.join(os.path.dirname(__file__), "..", "..")

D, HEADS, FF, LAYERS = 256, 4, 1024, 9
N_LATENT, LATENT_DIM, MAX_FRAMES, NFEATS = 16, 32, 196, 257
TIME_DIM, GUIDANCE_DIM, TEXT_DIM = 768, 256, 768


def configs():
    skel = json.load(open(os.path.join(ROOT, "data", "skeleton.json")))
    vae = {"nfeats": NFEATS, "d_model": D, "n_heads": HEADS, "ff_size": FF, "n_layers": LAYERS,
           "n_latent": N_LATENT, "latent_dim": LATENT_DIM, "max_frames": MAX_FRAMES}
    words = ["<pad>", "<unk>", "a", "person", "walks", "forward", "runs", "jumps", "waves", "the", "right", "left",
             "hand", "and", "turns", "around", "kicks", "dances", "slowly", "quickly"]
    text = {"vocab_size": len(words), "d_model": D, "n_heads": HEADS, "ff_size": FF, "n_layers": 3,
            "max_words": 24, "text_dim": TEXT_DIM}

    def den(guidance_dim):
        return {"n_latent": N_LATENT, "latent_dim": LATENT_DIM, "d_model": D, "n_heads": HEADS, "ff_size": FF,
                "n_layers": LAYERS, "text_dim": TEXT_DIM, "time_dim": TIME_DIM, "guidance_dim": guidance_dim}

    phase = {"parts": part_feature_indices(skel), "with_offset": False,
             "pae": {"hidden": 16, "channels": 2, "window": 41, "fps": 20}}

    def cn(guidance_dim):
        return {"denoiser": den(guidance_dim), "cond_hidden": D,
                "phase_encoder": {"phase_dim": 5 * 2 * 2, "channels": [64, 64], "kernel": 3,
                                  "n_latent": N_LATENT, "latent_dim": LATENT_DIM}}

    comps = {"vae": vae, "text_encoder": text, "denoiser_ddpm": den(0), "denoiser_lcm": den(GUIDANCE_DIM),
             "denoiser_flow": den(0), "phase_extractor": phase, "controlnet_lcm": cn(GUIDANCE_DIM),
             "controlnet_flow": cn(0)}
    return comps, words


def randomise_zero_init(module):
    """Re-initialise the Linears that training zero-initialises (all-zero weight) with PyTorch's default."""
    for m in module.modules():
        if isinstance(m, torch.nn.Linear) and not bool(m.weight.detach().abs().sum()):
            m.reset_parameters()


def build(name, cfg):
    if name == "vae":
        m = MotionVAE(cfg)
    elif name == "text_encoder":
        m = TextEncoder(cfg)
    elif name.startswith("denoiser_"):
        m = Denoiser(cfg)
    elif name.startswith("controlnet_"):
        m = PhaseControlNet(cfg)
    elif name == "phase_extractor":
        m = PhaseExtractor(cfg)
    else:
        raise ValueError(name)
    randomise_zero_init(m)
    state = dict(m.state_dict())
    if name == "vae":
        state["latent_mean"] = torch.zeros(N_LATENT, LATENT_DIM)
        state["latent_std"] = torch.ones(N_LATENT, LATENT_DIM)
    return state


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="build/paper_model")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    torch.manual_seed(args.seed)
    torch.set_num_threads(1)
    comps, words = configs()
    os.makedirs(args.out, exist_ok=True)
    manifest = {"name": "bpc-paper-size-random", "format_version": FORMAT_VERSION, "fps": 20,
                "licence": "random weights (benchmark only)", "skeleton": "skeleton.json", "vocabulary": words,
                "unconditional_text": "zeros",
                "schedule": {"num_train_steps": 1000, "beta_start": 0.00085, "beta_end": 0.012,
                             "beta_schedule": "scaled_linear", "ddim_steps_offset": 1,
                             "lcm_timesteps": {str(k): v for k, v in LCM_TIMESTEPS.items()},
                             "lcm_sigma_data": 0.5, "lcm_timestep_scaling": 10.0, "flow_time_scale": 1000.0},
                "sampling": {"ddim_steps": 50, "ddim_guidance": 7.5, "lcm_steps": 1, "lcm_guidance": 7.5,
                             "flow_steps": 20, "flow_guidance": 5.0, "control_strength": 1.0},
                "components": {}}
    stats = os.path.join(args.out, "motion_stats.npz")
    np.savez_compressed(stats, mean=np.zeros(NFEATS, np.float32), std=np.ones(NFEATS, np.float32))
    manifest["motion_stats"] = {"file": "motion_stats.npz", "sha256": sha256(stats)}
    total = 0
    for name, cfg in comps.items():
        path = os.path.join(args.out, name + ".npz")
        state = build(name, cfg)
        n = save_npz(path, state)
        total += n
        manifest["components"][name] = {"file": name + ".npz", "sha256": sha256(path), "config": cfg,
                                         "parameters": int(n), "tensors": len(state)}
    shutil.copy(os.path.join(ROOT, "data", "skeleton.json"), os.path.join(args.out, "skeleton.json"))
    with open(os.path.join(args.out, "model.json"), "w") as f:
        json.dump(manifest, f, indent=1)
    print("paper-size random model: %d components, %.2f M parameters in %s" % (len(comps), total / 1e6, args.out))


if __name__ == "__main__":
    main()
