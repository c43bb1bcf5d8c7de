"""Does a phase edit do what it says, as a user would try it? Runs the C++ CLI (`bpc generate`) with and
without the edit, same text, frames, seed and sampler, and measures both BVH files with the independent BVH
reader (`realism.positions_from_bvh`: forward kinematics of the written file, not the model's features):

    PYTHONPATH=tools /usr/bin/python3 -m bpc_ref.edit_check --bpc build/bpc \\
        --text "a person walks forward" --edit legs.F*=0.5 [--seeds 1-8] [--frames 120] [--sampler lcm]

Per seed, for the feet and the hands: the dominant frequency (Hz) and amplitude (cm) of the root-relative
trajectory along its main axis (`realism.oscillation`), and the root speed; then the median edited / unedited
ratio over seeds. An A x s edit should scale the edited part's amplitude by ~s, an F x f edit its frequency by
~f; the other parts' ratios should stay near 1. Prints a markdown table (--out writes it).
"""
from __future__ import annotations

import argparse
import os
import subprocess
import tempfile

import numpy as np

from .realism import oscillation, positions_from_bvh, root_frame

JOINTS = {"left foot": "Foot_L", "right foot": "Foot_R", "left hand": "Hand_L", "right hand": "Hand_R"}


def seeds_of(text):
    if "-" in text:
        a, b = text.split("-")
        return list(range(int(a), int(b) + 1))
    return [int(s) for s in text.split(",")]


def measure_bvh(path):
    pos, names, fps = positions_from_bvh(path)
    out = {"speed m/s": float(np.linalg.norm(np.diff(pos[:, 0, [0, 2]], axis=0), axis=1).mean() * fps)}
    for label, joint in JOINTS.items():
        amp, hz = oscillation(root_frame(pos, names, joint), fps)
        out[label + " cm"], out[label + " Hz"] = 100 * amp, hz
    return out


def generate(bpc, text, frames, seed, sampler, edits, path, extra=()):
    cmd = [bpc, "generate", "--text", text, "--frames", str(frames), "--seed", str(seed), "--sampler", sampler,
           "--out", path] + [a for e in edits for a in ("--edit", e)] + list(extra)
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError("%s failed (%d): %s" % (" ".join(cmd), r.returncode, r.stderr.strip()))


def run(args):
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for seed in seeds_of(args.seeds):
            base, edit = os.path.join(tmp, "base%d.bvh" % seed), os.path.join(tmp, "edit%d.bvh" % seed)
            # the unedited motion goes through the ControlNet too (an identity edit), so that the ratio is the
            # edit's effect and not the control's; --no-control-base compares with the uncontrolled motion
            base_edits = [] if args.no_control_base else ["all.A*=1"]
            generate(args.bpc, args.text, args.frames, seed, args.sampler, base_edits, base,
                     ("--edit-mode", args.edit_mode) if base_edits else ())
            generate(args.bpc, args.text, args.frames, seed, args.sampler, args.edit, edit,
                     ("--edit-mode", args.edit_mode))
            mb, me = measure_bvh(base), measure_bvh(edit)
            rows.append((mb, me))
    keys = list(rows[0][0])
    lines = ["`bpc generate --text \"%s\" --frames %d --sampler %s %s --edit-mode %s`, seeds %s; unedited = %s; "
             "medians over seeds" % (args.text, args.frames, args.sampler, " ".join("--edit " + e for e in args.edit),
                                     args.edit_mode,
                        args.seeds, "no control" if args.no_control_base else "the identity edit"), "",
             "| measure | unedited | edited | ratio |", "|---|---|---|---|"]
    for k in keys:
        b = np.array([r[0][k] for r in rows])
        e = np.array([r[1][k] for r in rows])
        ratio = np.median(e / np.where(b == 0, np.nan, b))
        lines.append("| %s | %.2f | %.2f | %.2f |" % (k, np.median(b), np.median(e), ratio))
    text = "\n".join(lines)
    print(text)
    if args.out:
        with open(args.out, "w") as f:
            f.write(text + "\n")
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--bpc", default="build/bpc")
    ap.add_argument("--text", required=True)
    ap.add_argument("--edit", action="append", required=True, help="as bpc generate --edit (repeatable)")
    ap.add_argument("--seeds", default="1-8", help="a-b or a,b,c")
    ap.add_argument("--frames", type=int, default=120)
    ap.add_argument("--sampler", default="lcm")
    ap.add_argument("--edit-mode", default="kinematic", choices=["kinematic", "control"],
                    help="as bpc generate --edit-mode (default kinematic)")
    ap.add_argument("--no-control-base", action="store_true",
                    help="compare with the uncontrolled motion instead of the identity edit")
    ap.add_argument("--out", default=None)
    run(ap.parse_args(argv))


if __name__ == "__main__":
    main()
