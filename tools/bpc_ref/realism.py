"""Realism report: does generated motion move like the capture? (issue 9)

    PYTHONPATH=tools /usr/bin/python3 -m bpc_ref.realism --bpc build/bpc --model data/model --src /tmp/bn \
        [--cache cache/motion] [--split test] [--samplers lcm ddim flow] [--seeds 6] [--out docs/realism.md]

For every content label with >= 3 clips in the split, real clips against the C++ library's output, at 60 / 120 /
196 frames and at the lengths of --seeds of the label's clips spread over its list (`own`); generation k (seed
k + 1) uses the caption of the k-th of those clips, so a label's rows mix its styles as its real clips do.
Everything is measured on joint positions from BVH files read with bpc_ref.bvh (the real clips: the dataset's
own BVH files; generated: the BVH that `bpc generate --out` writes), so the measure shares no code with the
model's features:

- speed: mean horizontal root (Hips) speed, m/s;
- foot / hand amplitude (cm) and dominant frequency (Hz) in the root frame (position minus the root, rotated
  into the heading frame): amplitude = sqrt(2) x the std along the joint's largest-variance axis after
  removing the linear trend (a sinusoid's amplitude), frequency = peak of the zero-padded Hann spectrum of
  that signal; feet for locomotion, the active hand(s) for waves and raises (the more moving hand, else);
- planted: fraction of foot-frames with the foot low (Foot or Toes within 5 cm of the floor) and its
  horizontal speed < 0.25 m/s; skating: mean horizontal speed of a low foot, cm/s;
- penetration: mean depth of the lowest foot joint below the floor, cm (the floor is y = 0, where both the
  model and the canonicalised real clips put it);
- jitter: mean norm of the third difference of all joint positions, m/s^3.

Medians over clips / generations. Real clips are whole source files (unmirrored), canonicalised like the
dataset (lowest foot over the clip at y = 0).

Long motions (issue 14): with `--long N` (e.g. 2000) the report is instead, per label and sampler, N-frame
generations (window by window) cut into consecutive 196-frame pieces, each piece measured like a 196-frame
generation, against 196-frame generations of the same caption and seeds: the median over pieces x seeds, the
spread of the per-piece medians (lowest / highest piece; does any stretch of the long motion drift?), and the
ratio long / single window per column.
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from .bvh import forward_kinematics, read_bvh

LENGTHS = (60, 120, 196)
LOCOMOTION = ("walk", "run", "dash", "walk-back", "walk-left", "walk-right", "walk-turn-left", "walk-turn-right")
FOOT_LOW_M, PLANT_SPEED = 0.05, 0.25


def positions_from_bvh(path):
    """Global joint positions [T, J, 3] in metres (file in cm), joint names, fps. The Bandai files' static
    joint_Root is kept out (its child Hips is the root of the 21-joint skeleton)."""
    b = read_bvh(path)
    trans, rots = b.local_transforms()
    pos, _ = forward_kinematics(b.parents, trans, rots)
    names = list(b.names)
    if names[0] == "joint_Root":
        pos, names = pos[:, 1:], names[1:]
    return pos / 100.0, names, b.fps


def heading_frame(pos, names):
    """Yaw [T] of the facing direction (across = hips + shoulders, as the dataset defines it)."""
    j = names.index
    across = (pos[:, j("UpperLeg_R")] - pos[:, j("UpperLeg_L")]) + (pos[:, j("UpperArm_R")] - pos[:, j("UpperArm_L")])
    fwd = np.cross(np.array([0.0, 1.0, 0.0]), across)
    return np.arctan2(fwd[:, 0], fwd[:, 2])


def root_frame(pos, names, joint):
    """Joint position relative to the root, in the heading frame [T, 3]."""
    psi = heading_frame(pos, names)
    rel = pos[:, names.index(joint)] - pos[:, 0]
    c, s = np.cos(-psi), np.sin(-psi)
    return np.stack([c * rel[:, 0] + s * rel[:, 2], rel[:, 1], -s * rel[:, 0] + c * rel[:, 2]], -1)


def oscillation(x, fps):
    """(amplitude m, dominant frequency Hz) of a [T, 3] trajectory along its largest-variance axis."""
    t = np.arange(len(x))
    x = x - np.stack([np.polyval(np.polyfit(t, x[:, k], 1), t) for k in range(3)], -1)
    w, v = np.linalg.eigh(np.cov(x.T))
    sig = x @ v[:, -1]
    amp = float(np.sqrt(2.0) * sig.std())
    n = max(1024, 1 << int(np.ceil(np.log2(len(sig) * 8))))
    spec = np.abs(np.fft.rfft(sig * np.hanning(len(sig)), n))
    freqs = np.fft.rfftfreq(n, 1.0 / fps)
    spec[freqs < 0.2] = 0.0  # below 0.2 Hz: drift, not a cycle
    return amp, float(freqs[int(np.argmax(spec))])


def measure(pos, names, fps, hands):
    """Every number of the report for one motion (pos [T, J, 3] m, y up)."""
    out = {}
    root = pos[:, 0]
    step = np.linalg.norm(np.diff(root[:, [0, 2]], axis=0), axis=1)
    out["speed"] = float(step.mean() * fps)
    for side in "LR":
        a, f = oscillation(root_frame(pos, names, "Foot_" + side), fps)
        out["foot_amp_" + side], out["foot_hz_" + side] = 100 * a, f
        a, f = oscillation(root_frame(pos, names, "Hand_" + side), fps)
        out["hand_amp_" + side], out["hand_hz_" + side] = 100 * a, f
    out["foot_amp"] = float(np.mean([out["foot_amp_L"], out["foot_amp_R"]]))
    out["foot_hz"] = float(np.mean([out["foot_hz_L"], out["foot_hz_R"]]))
    if hands is None:  # the more moving hand
        hands = ["L" if out["hand_amp_L"] > out["hand_amp_R"] else "R"]
    out["hand_amp"] = float(np.mean([out["hand_amp_" + s] for s in hands]))
    out["hand_hz"] = float(np.mean([out["hand_hz_" + s] for s in hands]))
    low_all, planted, skate = [], [], []
    for side in "LR":
        feet = pos[:, [names.index("Foot_" + side), names.index("Toes_" + side)]]
        h = feet[:, :, 1].min(1)
        v = np.linalg.norm(np.diff(feet[:, :, [0, 2]], axis=0), axis=-1).min(1) * fps  # [T-1]
        low = h[:-1] < FOOT_LOW_M
        low_all.append(low)
        planted.append(low & (v < PLANT_SPEED))
        skate.append(v[low])
    out["planted"] = float(np.mean(np.concatenate(planted)))
    sk = np.concatenate(skate)
    out["skate"] = float(100 * sk.mean()) if len(sk) else float("nan")
    lowest = pos[:, [names.index(n) for n in ("Foot_L", "Toes_L", "Foot_R", "Toes_R")], 1].min(1)
    out["penetration"] = float(100 * np.maximum(0.0, -lowest).mean())
    out["jitter"] = float(np.linalg.norm(np.diff(pos, n=3, axis=0), axis=-1).mean() * fps ** 3) if len(pos) > 3 else 0.0
    return out


def active_hands(content):
    if "both" in content:
        return ["L", "R"]
    if content.endswith("left-hand"):
        return ["L"]
    if content.endswith("right-hand"):
        return ["R"]
    return None


def real_clips(args):
    """{content: [(bvh path, frames at 20 fps, caption)]} of the split's unmirrored source files."""
    from .dataset import list_sources, load_split
    paths = {os.path.splitext(os.path.basename(p))[0]: p for p, _, _ in list_sources(args.src)}
    out = {}
    seen = set()
    for c in load_split(args.cache, args.split):
        if c["mirrored"] or c["source"] in seen:
            continue
        seen.add(c["source"])
        out.setdefault(c["content"], []).append((paths[c["source"]], len(c["features"]) + 1, c["captions"][0]))
    return {k: v for k, v in out.items() if len(v) >= 3}


def spread(clips, k):
    """k clips spread evenly over a label's list (sorted by source file, so neighbours often share a style): the
    generated rows of a label then mix its styles like the real median does."""
    return [clips[i * len(clips) // k] for i in range(k)]


def canonical(pos, names):
    feet = [names.index(n) for n in ("Foot_L", "Toes_L", "Foot_R", "Toes_R")]
    pos = pos.copy()
    pos[..., 1] -= pos[:, feet, 1].min()
    return pos


def generate_all(args, jobs, work):
    """jobs: list of (key, text, frames, seed, sampler) -> {key: bvh path}; `bpc generate` per job (a key with
    "raw" in its length field adds --no-foot-lock: the motion as decoded)."""
    def one(job):
        key, text, frames, seed, sampler = job
        out = os.path.join(work, "%s.bvh" % key)
        cmd = [args.bpc, "generate", "--model", args.model, "--text", text, "--frames", str(frames), "--seed",
               str(seed), "--sampler", sampler, "--out", out]
        if "raw" in key.split("_")[2]:
            cmd.append("--no-foot-lock")
        r = subprocess.run(cmd, capture_output=True, text=True, env=dict(os.environ, OMP_NUM_THREADS="1"))
        if r.returncode != 0:
            raise RuntimeError("%s failed: %s" % (" ".join(cmd), r.stderr.strip()))
        return key, out
    with ThreadPoolExecutor(args.jobs) as ex:
        return dict(ex.map(one, jobs))


def long_report(args, labels):
    """The --long report: {content: {sampler: {"single": [rows], "pieces": [[rows of piece i over seeds]]}}}."""
    piece = 196
    jobs = []
    for content, clips in sorted(labels.items()):
        caption = clips[0][2]
        for sampler in args.samplers:
            for s in range(args.seeds):
                jobs.append(("%s_%s_%d_%d" % (content, sampler, piece, s), caption, piece, s + 1, sampler))
                jobs.append(("%s_%s_long_%d" % (content, sampler, s), caption, args.long, s + 1, sampler))
    print("[realism] long motions: %d labels, %d generations" % (len(labels), len(jobs)), flush=True)
    out = {}
    with tempfile.TemporaryDirectory() as work:
        files = generate_all(args, jobs, work)
        for key, _, frames, _, sampler in jobs:
            content = key.split("_")[0]
            hands = active_hands(content)
            pos, names, fps = positions_from_bvh(files[key])
            d = out.setdefault(content, {}).setdefault(sampler, {"single": [], "pieces": []})
            if frames == piece:
                d["single"].append(measure(pos, names, fps, hands))
                continue
            for i in range(len(pos) // piece):
                if len(d["pieces"]) <= i:
                    d["pieces"].append([])
                d["pieces"][i].append(measure(pos[i * piece:(i + 1) * piece], names, fps, hands))
    return out


def render_long(report, args):
    lines = ["# Realism of long motions", "",
             "Generated by `python -m bpc_ref.realism --long %d` (tools/bpc_ref/realism.py; definitions in its "
             "docstring): for every label with >= 3 %s clips, its caption generated with %d seeds at %d frames "
             "(window by window, docs/long_motion.md) and at 196 frames (one window); each long motion cut into "
             "consecutive 196-frame pieces, every piece measured like a 196-frame motion on positions read back "
             "from the BVH. Rows: `196` = single windows (median over seeds); `long` = the pieces (median over "
             "pieces x seeds); `lowest` / `highest` = the piece whose median over seeds is lowest / highest "
             "(spread along the motion); `long / 196` = ratio of the medians." %
             (args.long, args.split, args.seeds, args.long), ""]
    head = "| label | motion | n | " + " | ".join(c[1] for c in COLS) + " |"
    lines += long_summary(report)
    for content in sorted(report):
        lines += ["## %s" % content, "", head, "|---" * (len(COLS) + 3) + "|"]
        for sampler, d in report[content].items():
            single = d["single"]
            flat = [r for p in d["pieces"] for r in p]
            per_piece = [{k: med(p, k) for k, _, _ in COLS} for p in d["pieces"]]
            lines.append("| %s | %s 196 | %d | " % (content, sampler, len(single)) +
                         " | ".join(f % med(single, k) for k, _, f in COLS) + " |")
            lines.append("| %s | %s long | %d | " % (content, sampler, len(flat)) +
                         " | ".join(f % med(flat, k) for k, _, f in COLS) + " |")
            for name, pick in (("lowest", min), ("highest", max)):
                lines.append("| %s | %s %s piece | %d | " % (content, sampler, name, len(d["pieces"])) +
                             " | ".join(f % pick(p[k] for p in per_piece) for k, _, f in COLS) + " |")
            ratio = [long_ratio(d, k) for k, _, _ in COLS]
            ratio = ["%.2f" % r if np.isfinite(r) else "-" for r in ratio]
            lines.append("| %s | %s long / 196 | | " % (content, sampler) + " | ".join(ratio) + " |")
        lines.append("")
    return "\n".join(lines) + "\n"


def long_summary(report):
    """Markdown lines: per measure, the ratio long / single window of the medians over every label x sampler row
    (median, range, rows within 0.8-1.25) and over the locomotion rows."""
    ratios = {k: [] for k, _, _ in COLS}
    loco = {k: [] for k, _, _ in COLS}
    for content, by_sampler in report.items():
        for d in by_sampler.values():
            for k, _, _ in COLS:
                r = long_ratio(d, k)
                if np.isfinite(r):
                    ratios[k].append(r)
                    if content in LOCOMOTION:
                        loco[k].append(r)
    lines = ["## Summary: long / single window", "",
             "| measure | median ratio | range | rows within 0.8-1.25 | locomotion rows: median, range |",
             "|---|---|---|---|---|"]
    for k, name, _ in COLS:
        v, lv = np.array(ratios[k]), np.array(loco[k])
        if not len(v):
            continue
        lines.append("| %s | %.2f | %.2f-%.2f | %d / %d | %s |" % (
            name, np.median(v), v.min(), v.max(), int(((v >= 0.8) & (v <= 1.25)).sum()), len(v),
            "%.2f, %.2f-%.2f" % (np.median(lv), lv.min(), lv.max()) if len(lv) else "-"))
    return lines + [""]


def long_ratio(d, key):
    """Median over the long motion's pieces / median over the single windows of one label x sampler (NaN when
    either is undefined or the single windows' is below one unit of the table's last digit, RESOLUTION: the
    ratio of two values that show as 0, e.g. a standing motion's skating, is noise)."""
    a, b = med([r for p in d["pieces"] for r in p], key), med(d["single"], key)
    return a / b if np.isfinite(a) and np.isfinite(b) and abs(b) >= RESOLUTION[key] else float("nan")


def med(rows, key):
    v = [r[key] for r in rows if np.isfinite(r[key])]
    return float(np.median(v)) if v else float("nan")


def run(args):
    t0 = time.time()
    labels = real_clips(args)
    if args.long:
        text = render_long(long_report(args, labels), args)
        print(text)
        if args.out:
            with open(args.out, "w") as f:
                f.write(text)
        print("[realism] %.1f min" % ((time.time() - t0) / 60), flush=True)
        return None
    report = {"real": {}, "gen": {}}
    jobs = []
    for content, clips in sorted(labels.items()):
        hands = active_hands(content)
        rows = []
        for path, _, _ in clips:
            pos, names, fps = positions_from_bvh(path)
            rows.append(measure(canonical(pos, names), names, fps, hands))
        report["real"][content] = rows
        picks = spread(clips, args.seeds)
        for sampler in args.samplers:
            for k, (_, frames, caption) in enumerate(picks):
                jobs.append(("%s_%s_own_%d" % (content, sampler, k), caption, min(frames, 196), k + 1, sampler))
                if args.raw:
                    jobs.append(("%s_%s_ownraw_%d" % (content, sampler, k), caption, min(frames, 196), k + 1, sampler))
            for n in LENGTHS:
                for s, (_, _, caption) in enumerate(picks):
                    jobs.append(("%s_%s_%d_%d" % (content, sampler, n, s), caption, n, s + 1, sampler))
    print("[realism] %d labels, %d generations" % (len(labels), len(jobs)), flush=True)
    with tempfile.TemporaryDirectory() as work:
        files = generate_all(args, jobs, work)
        for key, text, frames, seed, sampler in jobs:
            content = key.split("_")[0]
            pos, names, fps = positions_from_bvh(files[key])
            r = measure(pos, names, fps, active_hands(content))
            length = key.split("_")[2]
            report["gen"].setdefault(content, {}).setdefault(sampler, {}).setdefault(length, []).append(r)
    text = render(report, args)
    print(text)
    if args.out:
        with open(args.out, "w") as f:
            f.write(text)
        with open(os.path.splitext(args.out)[0] + ".json", "w") as f:
            json.dump({c: {"real": {k: med(report["real"][c], k) for k in report["real"][c][0]},
                           **{s: {n: {k: med(rows, k) for k in rows[0]} for n, rows in d.items()}
                              for s, d in report["gen"][c].items()}} for c in report["real"]}, f, indent=1)
    print("[realism] %.1f min" % ((time.time() - t0) / 60), flush=True)
    return report


COLS = [("speed", "speed m/s", "%.2f"), ("foot_hz", "foot Hz", "%.2f"), ("foot_amp", "foot amp cm", "%.1f"),
        ("hand_hz", "hand Hz", "%.2f"), ("hand_amp", "hand amp cm", "%.1f"), ("planted", "planted", "%.2f"),
        ("skate", "skate cm/s", "%.0f"), ("penetration", "penetr. cm", "%.1f"), ("jitter", "jitter m/s^3", "%.0f")]
RESOLUTION = {k: 10.0 ** -int(fmt[2]) for k, _, fmt in COLS}  # one unit of the last digit shown ("%.2f" -> 0.01)


def render(report, args):
    lines = ["# Realism report", "",
             "Generated by `python -m bpc_ref.realism` (tools/bpc_ref/realism.py; definitions in its docstring): "
             "%s split, real clips vs the C++ library (`bpc generate`, %d seeds, generation k with the caption of "
             "the k-th of %d of the label's clips spread over its styles), positions read back from BVH. "
             "Medians. `own` = at those clips' own lengths; `ownraw` = the same without the foot lock "
             "(`--no-foot-lock`: the motion as decoded); 60 / 120 / 196 = at that many frames." %
             (args.split, args.seeds, args.seeds), ""]
    head = "| label | motion | n | " + " | ".join(c[1] for c in COLS) + " |"
    for content in sorted(report["real"]):
        lines += ["## %s" % content, "", head, "|---" * (len(COLS) + 3) + "|"]
        rows = report["real"][content]
        lines.append("| %s | real | %d | " % (content, len(rows)) + " | ".join(f % med(rows, k) for k, _, f in COLS) + " |")
        for sampler, d in report["gen"][content].items():
            for length in ["own", "ownraw"] + [str(n) for n in LENGTHS]:
                rows = d.get(length, [])
                if rows:
                    lines.append("| %s | %s %s | %d | " % (content, sampler, length, len(rows)) +
                                 " | ".join(f % med(rows, k) for k, _, f in COLS) + " |")
        lines.append("")
    return "\n".join(lines) + "\n"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--bpc", default="build/bpc")
    ap.add_argument("--model", default="data/model")
    ap.add_argument("--src", required=True, help="the unpacked Bandai Namco data (folder with the two datasets)")
    ap.add_argument("--cache", default="cache/motion")
    ap.add_argument("--split", default="test")
    ap.add_argument("--samplers", nargs="+", default=["lcm", "ddim", "flow"])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--no-raw", dest="raw", action="store_false", help="skip the --no-foot-lock rows")
    ap.add_argument("--long", type=int, default=0, metavar="N",
                    help="the long-motion report instead: N-frame generations in 196-frame pieces vs single windows")
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    if args.long and args.long < 2 * 196:
        ap.error("--long %d: at least 392 frames (two 196-frame pieces)" % args.long)
    if not os.path.exists(args.bpc):
        sys.exit("realism: no bpc binary at %s (build it: cmake --build build --target bpc_cli)" % args.bpc)
    run(args)


if __name__ == "__main__":
    main()
