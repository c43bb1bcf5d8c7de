"""Does the phase extractor measure what the edits command? On real clips of a split: scale one part's motion
by s in joint space (augment.edit_clip, A) and time-warp it by f (F); the extractor's mean A of that part
should scale by ~s and its mean F by ~f, and the other parts' should stay (the issue-10 check).

    PYTHONPATH=tools /usr/bin/python3 -m bpc_ref.check_extractor --model data/model [--split test] [--clips 40]

Two protocols: the same random clips for every part, and per part clips whose content moves it (results.FIG_CONTENTS:
waves and gestures for the arms, locomotion for the legs and trunk; a part that stands still has no frequency to
scale). Two frequency columns: the mean of the extractor's F, and the phase-advance rate of the part's strongest
channel (control_metrics.phase_advance_hz, the closed-loop frequency measure of docs/results.md).

Prints two markdown tables (median ratio over clips, per part and command) and writes them to --out when given.
The model-free column is the part's root-relative joint-position std ratio (control_metrics-free: positions
from features.recover_from_ric of the edited features, the extractor not involved).
"""
import argparse
import json
import os
import random

import numpy as np
import torch

from .augment import JointClip, edit_clip
from .control_metrics import phase_advance_hz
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


COMMANDS = [("A", 0.5), ("A", 1.5), ("F", 0.5), ("F", 1.5)]
COLUMNS = ("extractor A ratio", "extractor F ratio", "phase-advance ratio", "other parts' A change (max)",
           "part pose-std ratio (model-free)")


def clip_sets(data, n_clips, seed=0):
    """The two protocols' clips (longer than 2 s): 'any' = the same n_clips random clips for every part; 'moving'
    = per part, n_clips random clips whose content moves it (results.FIG_CONTENTS)."""
    from .results import FIG_CONTENTS
    rng = random.Random(seed)
    pool = [i for i in range(len(data)) if data.lengths[i] >= 48]
    idx = rng.sample(pool, min(n_clips, len(pool)))
    moving = {p: rng.sample(c, min(n_clips, len(c))) for p in PARTS
              for c in [[i for i in pool if data.clips[i]["content"] in FIG_CONTENTS[p]]]}
    return {"any": {p: idx for p in PARTS}, "moving": moving}


def measure(ext, data, skel, clips_of):
    """{(part, kind, value): [(A ratio, F ratio, phase-advance ratio, leak, model-free ratio) per clip]}."""
    rows = {}
    for i in sorted(set(i for v in clips_of.values() for i in v)):
        raw = data.feats[i].numpy() * data.std + data.mean
        clip = JointClip(raw, skel)
        with torch.no_grad():
            base = ext.extract(data.feats[i][None])
        for part in [p for p in PARTS if i in clips_of[p]]:
            k = PARTS.index(part)
            for kind, value in COMMANDS:
                feats, (s, e) = edit_clip(clip, part, kind, value)
                x = torch.from_numpy(((feats - data.mean) / data.std).astype(np.float32))
                with torch.no_grad():
                    p = ext.extract(x[None])
                b_a = base["A"][0, s:e].mean(0)  # [5, K] over the same original frames
                b_f = base["F"][0, s:e].mean(0)
                ratio_a = float(p["A"][0, :, k].mean() / b_a[k].mean())
                ratio_f = float(p["F"][0, :, k].mean() / b_f[k].mean())
                adv = phase_advance_hz(p["A"][0, :, k].numpy(), p["S"][0, :, k].numpy(), skel.fps)
                adv_base = phase_advance_hz(base["A"][0, s:e, k].numpy(), base["S"][0, s:e, k].numpy(), skel.fps)
                ratio_adv = adv / adv_base if adv_base > 0 else float("nan")
                others = [j for j in range(len(PARTS)) if j != k]
                leak_a = float((p["A"][0].mean(0)[others].mean(-1) / b_a[others].mean(-1)).sub(1).abs().max())
                model_free = part_std(feats, skel, part) / part_std(raw[s:e], skel, part) if kind == "A" else float("nan")
                rows.setdefault((part, kind, value), []).append((ratio_a, ratio_f, ratio_adv, leak_a, model_free))
    return rows


def table(rows):
    lines = ["| part | command | clips | " + " | ".join(COLUMNS) + " |", "|---|---|---|" + "---|" * len(COLUMNS)]
    for part in PARTS:
        for kind, value in COMMANDS:
            vals = np.array(rows[(part, kind, value)])
            v = [float(np.median(c[np.isfinite(c)])) if np.isfinite(c).any() else float("nan") for c in vals.T]
            lines.append("| %s | %s x %.1f | %d | %s |" % (part, kind, value, len(vals), " | ".join(
                "-" if np.isnan(x) else "%.2f" % x for x in v)))
    return "\n".join(lines)


def run(args):
    torch.set_num_threads(args.threads)
    from .train import MotionData
    skel = load_skeleton()
    ext = load_extractor(args.model, args.checkpoint, args.config)
    data = MotionData(args.cache, args.split)
    sets = clip_sets(data, args.clips)
    tables = {name: table(measure(ext, data, skel, clips_of)) for name, clips_of in sets.items()}
    text = ("Medians over the clips of each row (longer than 2 s). **Any clip**: the same %d random clips for every "
            "part (a part that stands still in a clip has no frequency to scale).\n\n%s\n\n**Clips that move the "
            "part**: per part, %d random clips whose content moves it (waves and gestures for the arms, locomotion "
            "for the legs and the trunk; `results.FIG_CONTENTS`).\n\n%s\n\nExtractor F = the mean of the part's F "
            "over frames; phase advance = `control_metrics.phase_advance_hz` of its strongest channel (the "
            "closed-loop frequency of docs/results.md); model-free = the part's root-relative joint-position std "
            "(positions from the features, the extractor not involved)." % (
                args.clips, tables["any"], args.clips, tables["moving"]))
    print(text)
    if args.out:
        with open(args.out, "w") as f:
            f.write("# Extractor check\n\nDoes the phase extractor measure what the edits command? "
                    "(`python -m bpc_ref.check_extractor --model %s --split %s --clips %d`)\n\n%s\n" % (
                        args.checkpoint or args.model, args.split, args.clips, text))
    return tables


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
