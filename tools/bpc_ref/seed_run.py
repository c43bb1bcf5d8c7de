"""Seed a run folder from an exported model (data/model): the fallback on a machine that has no checkpoints.

    PYTHONPATH=tools /usr/bin/python3 -m bpc_ref.seed_run --run /work/runs/v3 --stages text pae

Writes runs/<name>/<stage>.pt as a finished checkpoint of the shipped weights for every stage named whose
component config in model.json equals the one the training config would build (a stage whose inputs did
not change need not be retrained, e.g. the text encoder and the phase extractor when only the VAE changed).
A stage that already has a checkpoint is left alone; a config that differs is refused, naming the keys.

Stages: text, pae, vae (with its latent statistics), denoiser, flow, lcm (the exported EMA student, as student
and EMA), control-lcm, control-flow (the Phase ControlNets: with every stage seeded but one retrained, the run
folder holds a whole model for `bpc_ref.export`). A seeded checkpoint has no optimiser state and step 0:
running the stage again with a larger `--steps` fine-tunes it from the committed weights (fresh optimiser,
warm-up and schedule), which is how a machine without the run folder continues from the committed model.
"""
import argparse
import json
import os
import sys

import numpy as np
import torch

from . import train as T

# stage -> (component in model.json, module key in the checkpoint, config the training code builds)
STAGES = {
    "text": ("text_encoder", "text", None),
    "pae": ("phase_extractor", "extractor", lambda cfg: T.phase_cfg(cfg)),
    "vae": ("vae", "vae", lambda cfg: cfg["vae"]),
    "denoiser": ("denoiser_ddpm", "denoiser", lambda cfg: T.denoiser_cfg(cfg)),
    "flow": ("denoiser_flow", "flow", lambda cfg: T.denoiser_cfg(cfg, backbone="flow")),
    "lcm": ("denoiser_lcm", "ema", lambda cfg: T.denoiser_cfg(cfg, cfg["lcm"]["guidance_dim"])),
    "control-lcm": ("controlnet_lcm", "controlnet", lambda cfg: T.controlnet_cfg(cfg, "lcm")),
    "control-flow": ("controlnet_flow", "controlnet", lambda cfg: T.controlnet_cfg(cfg, "flow")),
}
# tensors of an exported .npz that are checkpoint extras, not module parameters
EXTRAS = {"vae": ("latent_mean", "latent_std")}


def seed(args):
    with open(args.config) as f:
        cfg = json.load(f)
    with open(os.path.join(args.model, "model.json")) as f:
        meta = json.load(f)
    os.makedirs(args.run, exist_ok=True)
    for stage in args.stages:
        if stage not in STAGES:
            sys.exit("seed_run: stage %r cannot be seeded (choose from %s)" % (stage, ", ".join(sorted(STAGES))))
        comp, key, build = STAGES[stage]
        path = os.path.join(args.run, stage + ".pt")
        if os.path.exists(path):
            print("seed_run: %s exists, left alone" % path)
            continue
        if comp not in meta["components"]:
            sys.exit("seed_run: %s has no component %s" % (args.model, comp))
        shipped = meta["components"][comp]
        if stage == "text":
            want = T.text_cfg(cfg, T.Vocabulary(meta["vocabulary"][2:]))
        else:
            want = build(cfg)
        want = json.loads(json.dumps(want))  # tuples -> lists, as in model.json
        if want != shipped["config"]:
            diff = sorted(k for k in set(want) | set(shipped["config"]) if want.get(k) != shipped["config"].get(k))
            sys.exit("seed_run: %s's config differs from the shipped one in %s: retrain it" % (stage, diff))
        arrays = np.load(os.path.join(args.model, shipped["file"]))
        extras = EXTRAS.get(stage, ())
        state = {k: torch.from_numpy(arrays[k]) for k in arrays.files if k not in extras}
        ck = {"modules": {key: state}, "opt": None, "step": 0, "wall": 0.0, "final": True,
              "seeded_from": os.path.join(args.model, shipped["file"]), "sha256": shipped["sha256"]}
        for k in extras:
            ck[k] = torch.from_numpy(arrays[k])
        if stage == "lcm":
            ck["modules"]["student"] = state
        if stage == "text":
            ck["vocab"] = meta["vocabulary"]
        torch.save(ck, path)
        print("seed_run: %s <- %s" % (path, ck["seeded_from"]))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", default="tools/bpc_ref/configs/shipped.json")
    ap.add_argument("--model", default="data/model")
    ap.add_argument("--run", required=True)
    ap.add_argument("--stages", nargs="+", default=["text", "pae"])
    seed(ap.parse_args(argv))


if __name__ == "__main__":
    main()
