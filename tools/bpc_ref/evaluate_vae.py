"""Motion VAE reconstruction error on the held-out TEST split, as MPJPE in centimetres.

    PYTHONPATH=tools /usr/bin/python3 -m bpc_ref.evaluate_vae --run runs/shipped [--split test]

Each test clip is encoded (posterior mean), decoded at its own length, and both the real and the
reconstructed features are turned into global joint positions with recover_from_ric. Reported:
global MPJPE (trajectory included) and root-relative MPJPE (Hips subtracted per frame), and how much of
the real motion's oscillation survives: per clip, the temporal std of the root-relative hand and foot positions
in the reconstruction divided by that of the real clip (1 = all of it; a VAE that decodes a static mean pose
scores near 0), averaged over clips. For the wave clips (wave-right-hand, wave-left-hand) also the waving
hand's fast motion: the std of its root-relative position high-passed at 0.4 Hz (check_motion.high_pass; the
raise itself is slower), real and reconstructed, their per-clip ratio (median), and the dominant frequency of
that motion (median, Hz). The
generated motion can be no better than this round trip.
"""
import argparse
import json
import time

import numpy as np
import torch

from . import train as T
from .check_motion import dominant_hz, high_pass
from .features import recover_from_ric

WAVE_HAND = {"wave-right-hand": "Hand_R", "wave-left-hand": "Hand_L"}
WAVE_CUTOFF_HZ = 0.4  # below: the raise of the hand; above: the wave (real test waves: 0.5-0.9 Hz)


def fast_motion(p, j, fps=20.0, cutoff_hz=WAVE_CUTOFF_HZ):
    """Joint j's root-relative position (p [T, J, 3] numpy, m) high-passed at cutoff_hz with check_motion's filter:
    the norm of its per-axis temporal std (m) and the dominant frequency (Hz) of its largest-variance axis."""
    fast = high_pass(p[:, j] - p[:, 0], fps, cutoff_hz)
    var = fast.var(axis=0)
    return float(np.sqrt(var.sum())), dominant_hz(fast[:, int(np.argmax(var))], fps)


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
    waves = []  # (real fast std, recon fast std, real Hz, recon Hz)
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
        hand = WAVE_HAND.get(data.clips[i]["content"])
        if hand:
            (sr, fr), (sc, fc) = (fast_motion(q.numpy(), joints.index(hand)) for q in (p_real, p_rec))
            waves.append((sr, sc, fr, fc))
    res = {"split": args.split, "clips": len(data), "mpjpe_global_cm": 100 * glob / n,
           "mpjpe_root_relative_cm": 100 * rel / n,
           "oscillation_retained_hands_feet": sum(ratios) / len(ratios)}
    if waves:
        w = np.array(waves)
        res.update({"wave_clips": len(w), "wave_fast_std_cm_real": 100 * float(np.median(w[:, 0])),
                    "wave_fast_std_cm_recon": 100 * float(np.median(w[:, 1])),
                    "wave_fast_retained": float(np.median(w[:, 1] / np.maximum(w[:, 0], 1e-6))),
                    "wave_hz_real": float(np.median(w[:, 2])), "wave_hz_recon": float(np.median(w[:, 3]))})
    res["wall_s"] = round(time.time() - t0, 1)
    print(json.dumps(res))


if __name__ == "__main__":
    main()
