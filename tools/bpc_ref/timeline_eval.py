"""Does each segment of a text timeline score as its text? Evaluator R@3 per segment (docs/long_motion.md).

For each seed, the 12 texts below are shuffled into 4 timelines of 3 segments ("0:A; 5s:B; 10s:C", 300
frames) and generated with `bpc generate --timeline`; every segment (without its transitions) is read back from
the BVH (bvh.py -> features.py motion_to_features) and embedded with the evaluator (data/evaluator). R@1 / R@3:
each text ranks the 12 segments of its seed (one group per seed, 12 distinct texts: chance R@3 = 25 %). The
baseline is the same with each text generated alone (100 frames, one window).

    PYTHONPATH=tools /usr/bin/python3 -m bpc_ref.timeline_eval --bpc build/bpc --seeds 8 --work /tmp/tl_eval
"""
import argparse
import json
import os
import random
import subprocess
import sys

import numpy as np

from . import metrics as M
from .evaluator import load_evaluator
from .features import load_bvh_motion, motion_to_features

TEXTS = ["a person walks forward", "a person runs forward", "a person walks backward", "a person waves the right hand",
         "a person waves both hands", "a person raises both hands", "a person bows", "a person punches",
         "a person kicks", "a person slashes with a sword", "a person dances", "a person calls someone over"]
SEG = 100  # frames per segment (5 s)
# the segments without their transitions: starts 0, 100 -> 104 (whole 8-frame tokens), 200; transitions of
# 32 frames centred on 104 and 200
SPANS = [(0, 88), (120, 184), (216, 300)]


def features_of(bvh):
    pos, rots = load_bvh_motion(bvh)[:2]
    return motion_to_features(pos, rots)


def run(cmd):
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise SystemExit("timeline_eval: %s failed: %s" % (" ".join(cmd), r.stderr.strip()))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--bpc", default="build/bpc")
    ap.add_argument("--model", default="data/model")
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--work", default="/tmp/bpc_timeline_eval")
    ap.add_argument("--json", help="write the numbers here")
    args = ap.parse_args(argv)
    os.makedirs(args.work, exist_ok=True)
    ev = load_evaluator()
    seg_feats, seg_texts, base_feats, base_texts = [], [], [], []
    for seed in range(args.seeds):
        order = TEXTS[:]
        random.Random(seed).shuffle(order)
        for t in range(0, len(order), 3):
            texts = order[t:t + 3]
            out = os.path.join(args.work, "tl_%d_%d.bvh" % (seed, t))
            tl = "; ".join("%d:%s" % (i * SEG, x) for i, x in enumerate(texts))
            run([args.bpc, "generate", "--model", args.model, "--timeline", tl, "--frames", str(3 * SEG),
                 "--seed", str(seed), "--out", out])
            f = features_of(out)
            for i, x in enumerate(texts):
                a, b = SPANS[i]
                seg_feats.append(f[a:b])
                seg_texts.append(x)
        for x in order:
            out = os.path.join(args.work, "one_%d_%d.bvh" % (seed, TEXTS.index(x)))
            run([args.bpc, "generate", "--model", args.model, "--text", x, "--frames", str(SEG), "--seed", str(seed),
                 "--out", out])
            base_feats.append(features_of(out))
            base_texts.append(x)
    res = {}
    for name, feats, texts in (("timeline segments", seg_feats, seg_texts), ("single clips", base_feats, base_texts)):
        t_emb = ev.embed_texts(texts)
        m_emb = ev.embed_motions(feats)
        r = M.r_precision(t_emb, m_emb, top_k=3, group=len(TEXTS))
        per_pos = None
        if name == "timeline segments":  # R@3 by position in the timeline (first, middle, last segment)
            per_pos = []
            for pos in range(3):
                sel = [i for i in range(len(texts)) if i % 3 == pos]
                hits = 0
                for i in sel:
                    g = (i // len(TEXTS)) * len(TEXTS)
                    d = np.linalg.norm(m_emb[g:g + len(TEXTS)] - t_emb[i], axis=-1)
                    hits += int(np.sum(d < d[i - g]) < 3)
                per_pos.append(hits / len(sel))
        res[name] = {"R@1": float(r[0]), "R@3": float(r[2]), "n": len(texts), "R@3_by_position": per_pos,
                     "frames": [int(x.shape[0]) for x in feats[:3]]}
        print("%-18s R@1 %.3f  R@3 %.3f  (%d motions, groups of %d)%s" % (
            name, r[0], r[2], len(texts), len(TEXTS),
            "" if per_pos is None else "  R@3 first / middle / last segment %.2f / %.2f / %.2f" % tuple(per_pos)))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(res, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
