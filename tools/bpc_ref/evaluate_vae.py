"""Motion VAE reconstruction error on the held-out TEST split, as MPJPE in centimetres.

    PYTHONPATH=tools /usr/bin/python3 -m bpc_ref.evaluate_vae --run runs/shipped [--split test]

Each test clip is encoded (posterior mean), decoded at its own length, and both the real and the
reconstructed features are turned into global joint positions with recover_from_ric. Reported:
global MPJPE (trajectory included) and root-relative MPJPE (Hips subtracted per frame), and how much of
the real motion's oscillation survives: per clip, the temporal std of the root-relative hand and foot positions
in the reconstruction divided by that of the real clip (1 = all of it; a VAE that decodes a static mean pose
scores near 0), averaged over clips.
"""
import argparse
import json
import time

import numpy as np
import torch

from . import train as T
from .features import recover_from_ric


@torch.no_grad()
def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--config", default="tools/bpc_ref/configs/shipped.json")
    ap.add_argument("--cache", default="cache/motion")
    ap.add_argument("--run", default="runs/shipped")
    ap.add_argument("--split", default="test")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    t0 = time.time()
    data = T.MotionData(args.cache, args.split)
    ck = T.load_final(args, "vae")
    vae = T.MotionVAE(json.load(open(args.config))["vae"])
    vae.load_state_dict(ck["modules"]["vae"])
    vae.eval()
    mean, std = torch.from_numpy(data.mean), torch.from_numpy(data.std)
    glob, rel, n = 0.0, 0.0, 0
    joints = json.load(open("data/skeleton.json"))["joints"]
    ends = [joints.index(j) for j in ("Hand_L", "Hand_R", "Foot_L", "Foot_R")]
    ratios = []
    for i in range(len(data)):
        x = data.feats[i][None]
        mu, _ = vae.encode(x)
        y = vae.decode(mu, x.shape[1])
        p_real = recover_from_ric(x[0] * std + mean)
        p_rec = recover_from_ric(y[0] * std + mean)
        d = torch.linalg.norm(p_real - p_rec, dim=-1)
        glob += d.sum().item()
        rr = p_real - p_real[:, :1]
        rc = p_rec - p_rec[:, :1]
        rel += torch.linalg.norm(rr - rc, dim=-1).sum().item()
        n += d.numel()
        real_sd = rr[:, ends].std(0).norm(dim=-1)
        keep = real_sd > 0.01  # joints that move at least 1 cm
        if keep.any():
            ratios.append((rc[:, ends].std(0).norm(dim=-1)[keep] / real_sd[keep]).mean().item())
    res = {"split": args.split, "clips": len(data), "mpjpe_global_cm": 100 * glob / n,
           "mpjpe_root_relative_cm": 100 * rel / n,
           "oscillation_retained_hands_feet": sum(ratios) / len(ratios), "wall_s": round(time.time() - t0, 1)}
    print(json.dumps(res))


if __name__ == "__main__":
    main()
