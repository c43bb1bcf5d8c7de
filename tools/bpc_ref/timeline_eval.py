"""Does each segment of a text timeline score as its text? Evaluator R@3 per segment (docs/long_motion.md).

For each seed, the 12 texts below are shuffled into 4 timelines of 3 segments ("0:A; 5s:B; 10s:C", 300
frames) and generated with `bpc generate --timeline`; every segment (without its transitions) is read back from
the BVH (bvh.py -> features.py motion_to_features) and embedded with the evaluator (data/evaluator). R@1 / R@3:
each text ranks the 12 segments of its seed (one group per seed, 12 distinct texts: chance R@3 = 25 %). The
baseline is the same with each text generated alone (100 frames, one window).

    PYTHONPATH=tools /usr/bin/python3 -m bpc_ref.timeline_eval --bpc build/bpc --seeds 8 --work /tmp/tl_eval

With `--protocol test` the texts are instead the test split's captions (one per unmirrored clip, from the
dataset cache), shuffled and cut into groups of 32 as the T2M evaluation does (R-precision: each text ranks
the 32 motions of its group, repeated texts included; chance R@3 = 9.4 %); each group becomes 8 timelines of 4
segments (400 frames), and the baseline generates each caption alone (100 frames), same seed.

    PYTHONPATH=tools /usr/bin/python3 -m bpc_ref.timeline_eval --protocol test --groups 8 --cache cache/motion
"""
import argparse
import json
import os
import random
import re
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
TRANSITION = 32  # frames, centred on each (token-rounded) segment start; passed to the CLI


def features_of(bvh):
    pos, rots = load_bvh_motion(bvh)[:2]
    return motion_to_features(pos, rots)


def run(cmd):
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise SystemExit("timeline_eval: %s failed: %s" % (" ".join(cmd), r.stderr.strip()))
    return r.stdout + r.stderr


def generate_timeline(args, texts, seed, out):
    """[features of each segment without its transitions] of the timeline "0:A; 100:B; ..." (SEG frames each).
    The segment starts the library used (rounded to whole latent tokens) are read from its report line."""
    n = SEG * len(texts)
    tl = "; ".join("%d:%s" % (i * SEG, x) for i, x in enumerate(texts))
    said = run([args.bpc, "generate", "--model", args.model, "--timeline", tl, "--frames", str(n), "--transition",
                str(TRANSITION), "--seed", str(seed), "--out", out])
    m = re.search(r"segments at frames ([0-9 ]+)\)", said)
    if not m:
        raise SystemExit("timeline_eval: no 'segments at frames' in the output of bpc generate: " + said)
    starts = [int(x) for x in m.group(1).split()]
    h = TRANSITION // 2
    bounds = [0] + [a for s0 in starts[1:] for a in (s0 - h, s0 + h)] + [n]
    f = features_of(out)
    return [f[bounds[2 * i]:bounds[2 * i + 1]] for i in range(len(texts))]


def generate_alone(args, text, seed, out):
    run([args.bpc, "generate", "--model", args.model, "--text", text, "--frames", str(SEG), "--seed", str(seed),
         "--no-split", "--out", out])
    return features_of(out)


def test_captions(args):
    """One caption per unmirrored test clip, shuffled (seeded), a whole number of groups of 32."""
    from .dataset import load_split
    # ';' and ':' are the timeline's separators: a caption's own become commas
    caps = [c["captions"][0].replace(";", ",").replace(":", ",") for c in load_split(args.cache, "test")
            if not c["mirrored"]]
    random.Random(0).shuffle(caps)
    g = M.R_PRECISION_GROUP
    if len(caps) < g * args.groups:
        raise SystemExit("timeline_eval: %d test captions, %d groups of %d need %d" % (len(caps), args.groups, g, g * args.groups))
    return caps[:g * args.groups]


def collect(args):
    """(segment features, segment texts, baseline features, baseline texts, group size, segments per timeline)."""
    seg_feats, seg_texts, base_feats, base_texts = [], [], [], []
    if args.protocol == "test":
        caps, per, group = test_captions(args), 4, M.R_PRECISION_GROUP
        for gi in range(args.groups):
            block = caps[gi * group:(gi + 1) * group]
            for t in range(0, group, per):
                texts = block[t:t + per]
                seg_feats += generate_timeline(args, texts, gi, os.path.join(args.work, "tst_%d_%d.bvh" % (gi, t)))
                seg_texts += texts
            for i, x in enumerate(block):
                base_feats.append(generate_alone(args, x, gi, os.path.join(args.work, "tst_one_%d_%d.bvh" % (gi, i))))
                base_texts.append(x)
        return seg_feats, seg_texts, base_feats, base_texts, group, per
    for seed in range(args.seeds):
        order = TEXTS[:]
        random.Random(seed).shuffle(order)
        for t in range(0, len(order), 3):
            texts = order[t:t + 3]
            seg_feats += generate_timeline(args, texts, seed, os.path.join(args.work, "tl_%d_%d.bvh" % (seed, t)))
            seg_texts += texts
        for x in order:
            base_feats.append(generate_alone(args, x, seed, os.path.join(args.work, "one_%d_%d.bvh" % (seed, TEXTS.index(x)))))
            base_texts.append(x)
    return seg_feats, seg_texts, base_feats, base_texts, len(TEXTS), 3


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--bpc", default="build/bpc")
    ap.add_argument("--model", default="data/model")
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--work", default="/tmp/bpc_timeline_eval")
    ap.add_argument("--json", help="write the numbers here")
    ap.add_argument("--protocol", choices=["fixed", "test"], default="fixed",
                    help="fixed: the 12 texts above, a group per seed; test: the test split's captions in groups of 32")
    ap.add_argument("--groups", type=int, default=8, help="--protocol test: groups of 32 captions")
    ap.add_argument("--cache", default="cache/motion", help="--protocol test: the dataset cache")
    args = ap.parse_args(argv)
    os.makedirs(args.work, exist_ok=True)
    ev = load_evaluator()
    seg_feats, seg_texts, base_feats, base_texts, group, per = collect(args)
    res = {}
    for name, feats, texts in (("timeline segments", seg_feats, seg_texts), ("single clips", base_feats, base_texts)):
        t_emb = ev.embed_texts(texts)
        m_emb = ev.embed_motions(feats)
        r = M.r_precision(t_emb, m_emb, top_k=3, group=group)
        per_pos = None
        if name == "timeline segments":  # R@3 by position in the timeline (first, ..., last segment)
            per_pos = []
            for pos in range(per):
                sel = [i for i in range(len(texts)) if i % per == pos]
                hits = 0
                for i in sel:
                    g = (i // group) * group
                    d = np.linalg.norm(m_emb[g:g + group] - t_emb[i], axis=-1)
                    hits += int(np.sum(d < d[i - g]) < 3)
                per_pos.append(hits / len(sel))
        res[name] = {"R@1": float(r[0]), "R@3": float(r[2]), "n": len(texts), "group": group,
                     "R@3_by_position": per_pos, "frames": [int(x.shape[0]) for x in feats[:per]]}
        print("%-18s R@1 %.3f  R@3 %.3f  (%d motions, groups of %d)%s" % (
            name, r[0], r[2], len(texts), group,
            "" if per_pos is None else "  R@3 by segment (first .. last) " + " / ".join("%.2f" % x for x in per_pos)))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(res, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
