"""Export trained checkpoints (runs/<name>/*.pt) to the shipped model format: one .npz per component
(keys = state_dict names, float32, C order) + model.json (every size, vocabulary, checksums).

    PYTHONPATH=tools /usr/bin/python3 -m bpc_ref.export --run runs/shipped --out data/model [--flow-guide DIR]

--flow-guide DIR: a model directory whose flow backbone (denoiser_flow) becomes this model's autoguidance guide,
component denoiser_flow_guide (file copied byte for byte, config as there; docs/pipeline.md "Autoguidance"). The
shipped model's guide is the fifth shipped model's d_model 96 flow backbone: `git archive afbed71 data/model | tar
-x -C /tmp/m5`, then --flow-guide /tmp/m5/data/model (docs/models.md "Autoguidance").
"""
import argparse
import hashlib
import json
import os
import shutil

import numpy as np
import torch

from . import train as T
from .schedule import LCM_TIMESTEPS

# 2: the time-invariant VAE (frames_per_token) and the PAE norm key; readers of version 1 would ignore them
FORMAT_VERSION = 2


def sha256(path):
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def save_npz(path, state):
    arrays = {k: np.ascontiguousarray(v.detach().cpu().numpy().astype(np.float32)) for k, v in state.items()}
    np.savez_compressed(path, **arrays)
    return sum(a.size for a in arrays.values())


def component_states(args, cfg):
    """name -> (state dict, config) for every trained component that exists."""
    out = {}
    vae_ck = T.load_final(args, "vae")
    vstate = dict(vae_ck["modules"]["vae"])
    vstate["latent_mean"] = vae_ck["latent_mean"]
    vstate["latent_std"] = vae_ck["latent_std"]
    out["vae"] = (vstate, cfg["vae"])
    text_ck = T.load_final(args, "text")
    vocab = text_ck["vocab"]
    out["text_encoder"] = (text_ck["modules"]["text"], dict(cfg["text_encoder"], vocab_size=len(vocab)))
    den_ck = T.load_final(args, "denoiser")
    out["denoiser_ddpm"] = (den_ck["modules"]["denoiser"], T.denoiser_cfg(cfg))
    optional = [("lcm", "denoiser_lcm", lambda ck: ck["modules"]["ema"], T.denoiser_cfg(cfg, cfg["lcm"]["guidance_dim"])),
                ("flow", "denoiser_flow", lambda ck: ck["modules"]["flow"], T.denoiser_cfg(cfg, backbone="flow")),
                ("pae", "phase_extractor", lambda ck: ck["modules"]["extractor"], T.phase_cfg(cfg)),
                ("control-lcm", "controlnet_lcm", lambda ck: ck["modules"]["controlnet"],
                 T.controlnet_cfg(cfg, "lcm")),
                ("control-flow", "controlnet_flow", lambda ck: ck["modules"]["controlnet"], T.controlnet_cfg(cfg, "flow"))]
    for stage, name, get, ccfg in optional:
        if os.path.exists(os.path.join(args.run, stage + ".pt")):
            out[name] = (get(T.load_final(args, stage)), ccfg)
    return out, vocab


def add_flow_guide(manifest, guide_dir, out):
    """Copies guide_dir's denoiser_flow to `out` as denoiser_flow_guide and lists it in `manifest`; returns its
    parameter count. The guide must predict the same latent from the same text (checked here and by the loader)."""
    with open(os.path.join(guide_dir, "model.json")) as f:
        src = json.load(f)["components"].get("denoiser_flow")
    if src is None:
        raise SystemExit("export: --flow-guide %s: that model has no denoiser_flow" % guide_dir)
    den = manifest["components"].get("denoiser_flow")
    if den is None:
        raise SystemExit("export: --flow-guide needs this run's flow backbone (flow.pt)")
    for k in ("n_latent", "latent_dim", "text_dim"):
        if src["config"][k] != den["config"][k]:
            raise SystemExit("export: --flow-guide %s: %s %s differs from the flow backbone's %s"
                             % (guide_dir, k, src["config"][k], den["config"][k]))
    path = os.path.join(out, "denoiser_flow_guide.npz")
    shutil.copyfile(os.path.join(guide_dir, src["file"]), path)
    if sha256(path) != src["sha256"]:
        raise SystemExit("export: --flow-guide %s: %s does not match its model.json checksum" % (guide_dir, src["file"]))
    manifest["components"]["denoiser_flow_guide"] = dict(src, file="denoiser_flow_guide.npz")
    return int(src["parameters"])


def refresh_word_map(out, vocab):
    """The word map (word_map.json, tools/bpc_ref/wordmap.py) for this vocabulary: rebuilt from WordNet when it
    is installed; otherwise an existing map is kept only if every target is still a vocabulary word and no key
    has become one (the C++ loader refuses it otherwise), else removed with a warning."""
    from . import wordmap
    path = os.path.join(out, "word_map.json")
    if os.path.exists(os.path.join(wordmap.WORDNET_DIR, "data.verb")):
        wordmap.main([out])
        return
    if os.path.exists(path):
        with open(path) as f:
            word_map = json.load(f)["map"]
        if not set(word_map.values()) <= set(vocab) or set(word_map) & set(vocab):
            os.remove(path)
            print("export: warning: removed %s (targets outside the new vocabulary; install wordnet-base and run "
                  "python3 -m bpc_ref.wordmap %s)" % (path, out))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--config", default="tools/bpc_ref/configs/shipped.json")
    ap.add_argument("--cache", default="cache/motion")
    ap.add_argument("--run", default="runs/shipped")
    ap.add_argument("--out", default="data/model")
    ap.add_argument("--flow-guide", default=None, metavar="DIR",
                    help="a model directory whose denoiser_flow becomes denoiser_flow_guide (autoguidance)")
    args = ap.parse_args(argv)
    cfg = json.load(open(args.config))
    os.makedirs(args.out, exist_ok=True)
    comps, vocab = component_states(args, cfg)
    manifest = {"name": cfg["name"], "format_version": FORMAT_VERSION, "fps": cfg["fps"],
                "licence": "CC BY-NC 4.0 (trained on the Bandai-Namco-Research-Motiondataset)",
                "skeleton": "skeleton.json", "vocabulary": vocab, "unconditional_text": "zeros",
                "schedule": {"num_train_steps": 1000, "beta_start": 0.00085, "beta_end": 0.012,
                             "beta_schedule": "scaled_linear", "ddim_steps_offset": 1,
                             "lcm_timesteps": {str(k): v for k, v in LCM_TIMESTEPS.items()},
                             "lcm_sigma_data": 0.5, "lcm_timestep_scaling": 10.0, "flow_time_scale": 1000.0},
                "sampling": cfg["sampling"], "components": {}}
    stats = os.path.join(args.out, "motion_stats.npz")
    np.savez_compressed(stats, mean=np.load(os.path.join(args.cache, "mean.npy")).astype(np.float32),
                        std=np.load(os.path.join(args.cache, "std.npy")).astype(np.float32))
    manifest["motion_stats"] = {"file": "motion_stats.npz", "sha256": sha256(stats)}
    total = 0
    for name, (state, ccfg) in comps.items():
        path = os.path.join(args.out, name + ".npz")
        n = save_npz(path, state)
        total += n
        manifest["components"][name] = {"file": name + ".npz", "sha256": sha256(path), "config": ccfg,
                                         "parameters": int(n), "tensors": len(state)}
    if args.flow_guide:
        total += add_flow_guide(manifest, args.flow_guide, args.out)
    shutil.copy(os.path.join(os.path.dirname(__file__), "..", "..", "data", "skeleton.json"),
                os.path.join(args.out, "skeleton.json"))
    with open(os.path.join(args.out, "model.json"), "w") as f:
        json.dump(manifest, f, indent=1)
    refresh_word_map(args.out, vocab)
    size = sum(os.path.getsize(os.path.join(args.out, f)) for f in os.listdir(args.out))
    print("exported %d components, %.2f M parameters, %.1f MB in %s" % (len(manifest["components"]), total / 1e6, size / 1e6,
                                                                       args.out))


if __name__ == "__main__":
    main()
