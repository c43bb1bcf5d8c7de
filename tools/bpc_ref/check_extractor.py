"""Does the phase extractor measure what the edits command? On real clips of a split: scale one part's motion
by s in joint space (augment.edit_clip, A) and time-warp it by f (F); the extractor's mean A of that part
should scale by ~s and its mean F by ~f, and the other parts' should stay (the issue-10 check).

    PYTHONPATH=tools /usr/bin/python3 -m bpc_ref.check_extractor --model data/model [--split test] [--clips 40]

Prints a markdown table (median ratio over clips, per part and command) and writes it to --out when given.
The model-free column is the part's root-relative joint-position std ratio (control_metrics-free: positions
from features.recover_from_ric of the edited features, the extractor not involved).
"""
import argparse
import json
import os
import random

import numpy as np
import torch

from .augment import JointClip, PART_GROUPS, edit_clip
from .features import recover_from_ric
from .phase import PARTS, PhaseExtractor
from .skeleton import load_skeleton


def load_extractor(model_dir, checkpoint=None, config="tools/bpc_ref/configs/shipped.json"):
    """The extractor of an exported model, or of a training checkpoint (runs/<name>/pae.pt, trained with the
    training config `config`) when given."""
    if checkpoint:
        from .train import phase_cfg
        ext = PhaseExtractor(phase_cfg(json.load(open(config))))
        ext.load_state_dict(torch.load(checkpoint)["modules"]["extractor"])
        return ext.eval()
    meta = json.load(open(os.path.join(model_dir, "model.json")))
    comp = meta["components"]["phase_extractor"]
    ext = PhaseExtractor(comp["config"])
    arrays = np.load(os.path.join(model_dir, comp["file"]))
    ext.load_state_dict({k: torch.from_numpy(arrays[k]) for k in arrays.files})
    return ext.eval()


def part_std(feats, skel, part):
    pos = recover_from_ric(feats)
    joints = [skel.names.index(j) for j in skel.d["body_parts"][part]]
    rel = pos[:, joints] - pos[:, :1]
    return float(rel.std(0).sum())


def run(args):
    torch.set_num_threads(args.threads)
    from .train import MotionData
    skel = load_skeleton()
    ext = load_extractor(args.model, args.checkpoint, args.config)
    data = MotionData(args.cache, args.split)
    rng = random.Random(0)
    # clips that move: longer than 2 s
    pool = [i for i in range(len(data)) if data.lengths[i] >= 48]
    idx = rng.sample(pool, min(args.clips, len(pool)))
    commands = [("A", 0.5), ("A", 1.5), ("F", 0.5), ("F", 1.5)]
    rows = {}
    for i in idx:
        raw = data.feats[i].numpy() * data.std + data.mean
        clip = JointClip(raw, skel)
        with torch.no_grad():
            base = ext.extract(data.feats[i][None])
        for part in PARTS:
            for kind, value in commands:
                feats, (s, e) = edit_clip(clip, part, kind, value)
                x = torch.from_numpy(((feats - data.mean) / data.std).astype(np.float32))
                with torch.no_grad():
                    p = ext.extract(x[None])
                k = PARTS.index(part)
                b_a = base["A"][0, s:e].mean(0)  # [5, K] over the same original frames
                b_f = base["F"][0, s:e].mean(0)
                ratio_a = float(p["A"][0, :, k].mean() / b_a[k].mean())
                ratio_f = float(p["F"][0, :, k].mean() / b_f[k].mean())
                others = [j for j in range(len(PARTS)) if j != k]
                leak_a = float((p["A"][0].mean(0)[others].mean(-1) / b_a[others].mean(-1)).sub(1).abs().max())
                model_free = part_std(feats, skel, part) / part_std(raw[s:e], skel, part) if kind == "A" else float("nan")
                rows.setdefault((part, kind, value), []).append((ratio_a, ratio_f, leak_a, model_free))
    lines = ["| part | command | extractor A ratio | extractor F ratio | other parts' A change (max) | part pose-std ratio (model-free) |",
             "|---|---|---|---|---|---|"]
    for (part, kind, value), vals in rows.items():
        v = np.median(np.array(vals), 0)
        lines.append("| %s | %s x %.1f | %.2f | %.2f | %.2f | %s |" % (part, kind, value, v[0], v[1], v[2],
                                                                      "-" if np.isnan(v[3]) else "%.2f" % v[3]))
    text = "\n".join(lines)
    print(text)
    if args.out:
        with open(args.out, "w") as f:
            f.write("# Extractor check\n\nDoes the phase extractor measure what the edits command? "
                    "(`python -m bpc_ref.check_extractor --model %s --split %s --clips %d`), medians over"
                    " %d clips:\n\n%s\n" % (args.checkpoint or args.model, args.split, args.clips, len(idx), text))
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", default="data/model")
    ap.add_argument("--checkpoint", default=None, help="a pae.pt training checkpoint instead of the model's")
    ap.add_argument("--config", default="tools/bpc_ref/configs/shipped.json", help="training config of --checkpoint")
    ap.add_argument("--cache", default="cache/motion")
    ap.add_argument("--split", default="test")
    ap.add_argument("--clips", type=int, default=40)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out", default=None)
    run(ap.parse_args(argv))


if __name__ == "__main__":
    main()
