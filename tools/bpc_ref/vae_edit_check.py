"""Can the VAE carry a phase edit? (issue 10) Test split, no generation: each test clip whose content moves the
part is edited in joint space (augment.edit_clip: the part's rotations scaled about their mean, A x s), and the
edit's realised size is measured on joint positions before and after a VAE round trip (encode -> decode, posterior
mean). A ControlNet works in the VAE's latent space, so what the round trip loses no ControlNet can realise.

    PYTHONPATH=tools /usr/bin/python3 -m bpc_ref.vae_edit_check --vae RUN/vae.pt [--vae OTHER/vae.pt ...]

Prints per VAE and group: the log-log slope of the realised ratio (root-relative pose std of the part's joints,
edited / unedited) against the commanded scale, for the edited features themselves and after the round trip,
and the round trip's reconstruction error of the unedited test clips (mean root-relative joint position error,
cm).
"""
from __future__ import annotations

import argparse
import json

import numpy as np
import torch

from .augment import JointClip, edit_clip
from .control_probe import LOCOMOTION, RIGHT_ARM
from .features import recover_from_ric
from .models import MotionVAE
from .skeleton import load_skeleton

GROUPS = {"right_up": RIGHT_ARM, "legs": LOCOMOTION}   # the probe's clip selection
SCALES = (0.5, 0.75, 1.25, 1.5)


def pose_std(pos, joints):
    return float((pos[:, joints] - pos[:, :1]).std(0).sum())


def check(vae_paths, config, cache, max_clips=20):
    from .train import MotionData
    cfg = json.load(open(config))
    data = MotionData(cache, "test")
    skel = load_skeleton()
    vaes = []
    for p in vae_paths:
        vae = MotionVAE(cfg["vae"], dropout=0.0)
        vae.load_state_dict(torch.load(p)["modules"]["vae"])
        vaes.append(vae.eval())
    pos = lambda f: recover_from_ric(np.asarray(f, dtype=np.float64) * data.std + data.mean)
    norm = lambda raw: torch.from_numpy(((raw - data.mean) / data.std).astype(np.float32))

    @torch.no_grad()
    def round_trip(vae, feats):
        mu, _ = vae.encode(feats[None])
        return vae.decode(mu, feats.shape[0])[0].numpy()

    out = {}
    for group, contents in GROUPS.items():
        joints = skel.part(group)
        clips = [i for i, c in enumerate(data.clips) if c["content"] in contents and data.lengths[i] >= 48][:max_clips]
        rows = {k: [] for k in ["raw"] + list(range(len(vaes)))}
        errs = [[] for _ in vaes]
        for i in clips:
            raw = data.feats[i].numpy() * data.std + data.mean
            clip = JointClip(raw, skel)
            same, _ = edit_clip(clip, group, "A", 1.0)
            p_same = pos(same)
            rt_same = [pos(round_trip(v, norm(same))) for v in vaes]
            for k, v in enumerate(vaes):
                rel = lambda q: q - q[:, :1]   # root-relative: the integrated root path drifts on its own
                errs[k].append(100 * float(np.linalg.norm(rel(rt_same[k]) - rel(p_same), axis=-1).mean()))
            for s in SCALES:
                edited, _ = edit_clip(clip, group, "A", s)
                rows["raw"].append((s, pose_std(pos(edited), joints) / pose_std(p_same, joints)))
                for k, v in enumerate(vaes):
                    rt = pos(round_trip(v, norm(edited)))
                    rows[k].append((s, pose_std(rt, joints) / pose_std(rt_same[k], joints)))
        slope = lambda r: float(np.polyfit(np.log([a for a, _ in r]), np.log([b for _, b in r]), 1)[0])
        at = lambda r, s: float(np.median([b for a, b in r if a == s]))
        out[group] = {"clips": len(clips), "raw": {"slope": slope(rows["raw"]), "x0.5": at(rows["raw"], 0.5),
                                                   "x1.5": at(rows["raw"], 1.5)},
                      "vae": [{"path": vae_paths[k], "slope": slope(rows[k]), "x0.5": at(rows[k], 0.5),
                               "x1.5": at(rows[k], 1.5), "rec_cm": float(np.mean(errs[k]))} for k in range(len(vaes))]}
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--vae", action="append", required=True, help="a run's vae.pt (repeat to compare)")
    ap.add_argument("--config", default="tools/bpc_ref/configs/shipped.json")
    ap.add_argument("--cache", default="cache/motion")
    ap.add_argument("--clips", type=int, default=20, help="test clips per group")
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    res = check(a.vae, a.config, a.cache, a.clips)
    print("| group | clips | VAE | log-slope | A x0.5 | A x1.5 | reconstruction error (cm) |")
    print("|---|---|---|---|---|---|---|")
    for g, r in res.items():
        print("| %s | %d | (edited features, no VAE) | %.2f | %.2f | %.2f | - |" % (
            g, r["clips"], r["raw"]["slope"], r["raw"]["x0.5"], r["raw"]["x1.5"]))
        for v in r["vae"]:
            print("| %s | %d | %s | %.2f | %.2f | %.2f | %.2f |" % (g, r["clips"], v["path"], v["slope"], v["x0.5"],
                                                                  v["x1.5"], v["rec_cm"]))
    if a.json:
        json.dump(res, open(a.json, "w"), indent=1)


if __name__ == "__main__":
    main()
