"""Does a generated motion do what its text says? Numbers for the eye-check of issue 4.

    PYTHONPATH=tools /usr/bin/python3 -m bpc_ref.check_motion --content wave-right-hand gen1.json [gen2.json ...]

Each file is the C++ CLI's `--json` output (`bpc generate ... --json FILE`). For each motion and for the
held-out TEST clips of the given content label (dataset cache, `--cache`), it prints:

- travel: root path length on the ground plane (m), mean speed (m/s) and straightness (net displacement /
  path length: 1 = a straight line);
- for each hand and foot: oscillation = temporal std of its root-relative position (cm, the norm over the
  three axes), fast = the same after subtracting a 1/FAST_HZ-second moving average (cm: waving and
  stepping, not a slow raise), and its dominant frequency (Hz, peak of the spectrum of the detrended root-relative
  trajectory, largest-variance axis);
- foot lift: temporal std of each foot's height above the ground (cm).

A wave should show one hand oscillating at roughly the real clips' level and frequency while the other stays
still; a walk should travel at the real clips' speed with both feet lifting alternately.
"""
import argparse
import json

import numpy as np

END_EFFECTORS = ("Hand_L", "Hand_R", "Foot_L", "Foot_R")
FAST_HZ = 0.75  # below: raising / lowering a hand, turning; above: waving, stepping


def high_pass(x, fps, cutoff=FAST_HZ):
    """x [T, ...] minus its centred moving average over 1/cutoff seconds (edges replicated): what is left is
    the motion faster than about `cutoff` Hz."""
    w = max(1, int(round(fps / cutoff)))
    pad = np.concatenate([np.repeat(x[:1], w // 2, 0), x, np.repeat(x[-1:], w - 1 - w // 2, 0)], 0)
    c = np.cumsum(np.concatenate([np.zeros_like(x[:1]), pad], 0), axis=0)
    return x - (c[w:] - c[:-w]) / w


def dominant_hz(x, fps):
    """Peak frequency (Hz) of a 1-D signal after removing its linear trend; 0 for fewer than 8 samples."""
    if len(x) < 8:
        return 0.0
    t = np.arange(len(x))
    x = x - np.polyval(np.polyfit(t, x, 1), t)
    spec = np.abs(np.fft.rfft(x * np.hanning(len(x))))
    freqs = np.fft.rfftfreq(len(x), 1.0 / fps)
    spec[0] = 0.0
    return float(freqs[int(np.argmax(spec))])


def summarise(positions, joints, fps):
    """positions [T, J, 3] global (m, Y up) -> dict of the numbers in the module docstring."""
    p = np.asarray(positions, dtype=np.float64)
    root = p[:, 0]
    step = np.linalg.norm(np.diff(root[:, [0, 2]], axis=0), axis=1)
    net = float(np.linalg.norm(root[-1, [0, 2]] - root[0, [0, 2]]))
    out = {"frames": p.shape[0], "travel_m": float(step.sum()),
           "speed_mps": float(step.sum() / max(1, p.shape[0] - 1) * fps),
           "straightness": net / max(float(step.sum()), 1e-9)}
    for name in END_EFFECTORS:
        rel = p[:, joints.index(name)] - root
        var = rel.var(axis=0)
        out[name + "_osc_cm"] = float(100 * np.sqrt(var.sum()))
        out[name + "_fast_cm"] = float(100 * np.sqrt(high_pass(rel, fps).var(axis=0).sum())) if len(rel) >= 8 else 0.0
        out[name + "_hz"] = dominant_hz(rel[:, int(np.argmax(var))], fps)
    for name in ("Foot_L", "Foot_R"):
        out[name + "_lift_cm"] = float(100 * p[:, joints.index(name), 1].std())
    return out


def real_summaries(cache, split, content, joints, fps):
    from .dataset import load_split
    from .features import recover_from_ric
    return [summarise(recover_from_ric(c["features"].astype(np.float64)), joints, fps)
            for c in load_split(cache, split) if c["content"] == content]


def table(rows):
    keys = ["travel_m", "speed_mps", "straightness"] + \
        [e + s for e in END_EFFECTORS for s in ("_osc_cm", "_fast_cm", "_hz")] + \
        ["Foot_L_lift_cm", "Foot_R_lift_cm"]
    lines = ["| motion | " + " | ".join(keys) + " |", "|---" * (len(keys) + 1) + "|"]
    for label, r in rows:
        lines.append("| %s | " % label + " | ".join("%.2f" % r[k] for k in keys) + " |")
    return "\n".join(lines)


def mean_of(summaries):
    return {k: float(np.mean([s[k] for s in summaries])) for k in summaries[0]}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("motions", nargs="+", help="JSON files written by `bpc generate --json`")
    ap.add_argument("--content", required=True, help="content label of the real clips to compare with")
    ap.add_argument("--cache", default="cache/motion")
    ap.add_argument("--split", default="test")
    args = ap.parse_args(argv)
    rows = []
    joints = fps = None
    for path in args.motions:
        with open(path) as f:
            m = json.load(f)
        joints, fps = m["joints"], float(m["fps"])
        rows.append((path, summarise(m["positions"], joints, fps)))
    real = real_summaries(args.cache, args.split, args.content, joints, fps)
    if not real:
        raise SystemExit("no %s clips with content %r in %s" % (args.split, args.content, args.cache))
    rows.append(("real %s clips, mean of %d (%s split)" % (args.content, len(real), args.split), mean_of(real)))
    print(table(rows))


if __name__ == "__main__":
    main()
