"""Seams of a windowed motion: joint-velocity discontinuity at the window seams vs the motion's own variation.

`bpc generate --frames N` beyond the model's window (and `--timeline`) generates window by window; consecutive
windows share `overlap` frames, cross-faded. This reads the BVH the CLI wrote (tools/bpc_ref/bvh.py), computes
every joint's global position, and measures per frame t the velocity change

    d_t = mean over joints |v_t - v_{t-1}|,  v_t = p_{t+1} - p_t   (m / frame^2, the BVH in centimetres)

A seam is the overlap of two windows, [start, start + overlap). Its discontinuity is the largest d_t within it
(+-2 frames). The motion's own variation is the same statistic over every other span of that length that
lies inside one window (no seam): the seam's value should be no larger than those (its percentile among
them is reported). Also: the feet's movement about the hips in the blends against elsewhere (a cross-fade of
two versions that disagree shrinks the movement, which the velocity measure does not see), the root height per
window (drift) and the largest foot speed change at seams.

    PYTHONPATH=tools python3 -m bpc_ref.seams long.bvh --window 196 --overlap 32 [--json out.json]
    PYTHONPATH=tools python3 -m bpc_ref.seams tl.bvh --seams 88:32,148:32     (start:length of each blend)

--window / --overlap reproduce Model::plan_windows for one text (windows of `window` frames starting every
window - overlap frames); the shipped model's window is 196 frames (49 latent tokens of 4 frames; the
8-frame-token models before it: 192).
"""
import argparse
import json
import sys

import numpy as np

from .bvh import forward_kinematics, read_bvh

FEET = ("Foot_L", "Toes_L", "Foot_R", "Toes_R")  # the Bandai skeleton
HIPS = "Hips"


def positions(path):
    """[T, J, 3] global joint positions in metres (the BVH in centimetres, as bpc writes it) and joint names."""
    b = read_bvh(path)
    trans, rots = b.local_transforms()
    pos, _ = forward_kinematics(b.parents, trans, rots)
    return pos / 100.0, b.names


def plan_seams(n_frames, window, overlap):
    """(start, length) of every blend of a one-text windowed generation (Model::plan_windows)."""
    seams, s = [], 0
    while s + window < n_frames:
        s += window - overlap
        seams.append((s, overlap))
    return seams


def velocity_change(pos):
    """d_t for t = 1 .. T - 2 (index t - 1): mean over joints of |v_t - v_{t-1}|."""
    v = np.diff(pos, axis=0)
    return np.linalg.norm(np.diff(v, axis=0), axis=-1).mean(axis=-1)


def measure(pos, names, seams, margin=2):
    T = pos.shape[0]
    d = velocity_change(pos)  # d[i] is frame i + 1
    frame_d = np.full(T, np.nan)
    frame_d[1:T - 1] = d
    in_seam = np.zeros(T, bool)
    for s, n in seams:
        in_seam[max(0, s - margin):min(T, s + n + margin)] = True
    out = {"frames": int(T), "n_seams": len(seams)}
    span = max(n for _, n in seams) + 2 * margin if seams else 32
    # the motion's own variation: the max of d over every seam-free span of the seam's length
    own = []
    for a in range(1, T - 1 - span):
        if not in_seam[a:a + span].any():
            own.append(np.nanmax(frame_d[a:a + span]))
    own = np.array(own)
    per = []
    for s, n in seams:
        a, b = max(1, s - margin), min(T - 1, s + n + margin)
        mx = float(np.nanmax(frame_d[a:b]))
        per.append({"start": int(s), "length": int(n), "max_d": mx,
                    "percentile_of_own": float((own < mx).mean() * 100) if own.size else None})
    seam_max = np.array([p["max_d"] for p in per]) if per else np.zeros(0)
    out["own"] = {"spans": int(own.size), "span_frames": int(span),
                  "median_max_d": float(np.median(own)) if own.size else None,
                  "p95_max_d": float(np.percentile(own, 95)) if own.size else None,
                  "max_max_d": float(own.max()) if own.size else None,
                  "mean_d": float(np.nanmean(frame_d[~in_seam])),
                  "p95_d": float(np.nanpercentile(frame_d[~in_seam], 95))}
    out["seams"] = {"mean_max_d": float(seam_max.mean()) if per else None,
                    "max_max_d": float(seam_max.max()) if per else None,
                    "median_percentile": float(np.median([p["percentile_of_own"] for p in per])) if per and own.size else None,
                    "ratio_mean_to_own_median": float(seam_max.mean() / np.median(own)) if per and own.size else None}
    out["per_seam"] = per
    # root height drift: mean hips height per 192-frame block (joint_Root is on the ground)
    root_y = pos[:, names.index(HIPS) if HIPS in names else 0, 1]
    blocks = [float(root_y[i:i + 192].mean()) for i in range(0, T, 192) if T - i >= 48]
    out["root_height"] = {"first_block": blocks[0], "last_block": blocks[-1],
                          "min_block": min(blocks), "max_block": max(blocks)}
    feet = [names.index(f) for f in FEET if f in names]
    if feet and per and HIPS in names:
        # Blending two versions of a movement that disagree (e.g. two step phases) shrinks it: the feet's
        # movement about the hips (std over the blend) against the same over seam-free spans of that length.
        rel = pos[:, feet] - pos[:, names.index(HIPS)][:, None]
        amp = lambda a, b: float(rel[a:b].std(axis=0).mean())
        blend = [amp(s, s + n) for s, n in seams if s + n <= T]
        ov = max(n for _, n in seams)  # spans as long as a blend
        free = [amp(a, a + ov) for a in range(0, T - ov, 4) if not in_seam[a:a + ov].any()]
        if blend and free:
            out["blend_amplitude"] = {"seams_mean": float(np.mean(blend)), "own_median": float(np.median(free)),
                                      "ratio": float(np.mean(blend) / np.median(free))}
    if feet and per:
        fv = np.linalg.norm(np.diff(pos[:, feet], axis=0), axis=-1)  # [T-1, feet]
        fa = np.abs(np.diff(fv, axis=0)).max(axis=-1)                # [T-2]
        fa_frame = np.full(T, np.nan)
        fa_frame[1:T - 1] = fa
        out["feet"] = {"seam_max_speed_change": float(max(np.nanmax(fa_frame[max(1, s - margin):s + n + margin])
                                                          for s, n in seams)),
                       "own_p95_speed_change": float(np.nanpercentile(fa_frame[~in_seam], 95)),
                       "own_max_speed_change": float(np.nanmax(fa_frame[~in_seam]))}
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("bvh")
    ap.add_argument("--window", type=int, default=196, help="window frames (%(default)s)")
    ap.add_argument("--overlap", type=int, default=32, help="overlap frames (%(default)s)")
    ap.add_argument("--seams", help="explicit blends start:length,start:length (a timeline's transitions)")
    ap.add_argument("--json", help="write every number here")
    ap.add_argument("--max-ratio", type=float, help="exit 1 when the seams' mean velocity change exceeds this "
                    "multiple of the motion's own (median over seam-free spans): a test")
    args = ap.parse_args(argv)
    pos, names = positions(args.bvh)
    if args.seams:
        seams = [tuple(int(x) for x in s.split(":")) for s in args.seams.split(",") if s]
    else:
        seams = plan_seams(pos.shape[0], args.window, args.overlap)
    r = measure(pos, names, seams)
    r["file"] = args.bvh
    o, s = r["own"], r["seams"]
    print("%s: %d frames, %d seams" % (args.bvh, r["frames"], r["n_seams"]))
    if s["mean_max_d"] is not None:
        print("velocity change at seams (max over each blend +-2 frames): mean %.4f, max %.4f m/frame^2"
              % (s["mean_max_d"], s["max_max_d"]))
        print("own variation (max over seam-free %d-frame spans, %d spans): median %.4f, p95 %.4f, max %.4f"
              % (o["span_frames"], o["spans"], o["median_max_d"], o["p95_max_d"], o["max_max_d"]))
        print("seam / own median: %.2f; seams' median percentile among own spans: %.0f"
              % (s["ratio_mean_to_own_median"], s["median_percentile"]))
    rh = r["root_height"]
    print("hips height per 192-frame block: first %.3f m, last %.3f m, range %.3f .. %.3f m"
          % (rh["first_block"], rh["last_block"], rh["min_block"], rh["max_block"]))
    if "blend_amplitude" in r:
        print("feet's movement about the hips in the blends / elsewhere: %.2f (1 = not damped)"
              % r["blend_amplitude"]["ratio"])
    if "feet" in r:
        f = r["feet"]
        print("foot speed change: seams max %.4f, elsewhere p95 %.4f max %.4f m/frame"
              % (f["seam_max_speed_change"], f["own_p95_speed_change"], f["own_max_speed_change"]))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(r, fh, indent=1)
    if args.max_ratio is not None:
        ratio = s["ratio_mean_to_own_median"]
        if ratio is None or not ratio <= args.max_ratio:
            print("seams: FAIL: seam / own ratio %s is above %g" % (ratio, args.max_ratio), file=sys.stderr)
            return 1
        print("seams: ok: ratio %.2f <= %g" % (ratio, args.max_ratio))
    return 0


if __name__ == "__main__":
    sys.exit(main())
