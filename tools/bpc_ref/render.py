"""Stick-figure strips for eyeballing motions (matplotlib, Agg backend).

Colours: left side (_L) blue, right side (_R) red, trunk black. Front view = x-y as seen from +Z
(the camera looks at the character's face after canonicalisation, so the character's left (+X) is on the
image right); top view = x-z.
"""
from __future__ import annotations

from typing import Optional, Sequence

import numpy as np


def render_strip(positions: np.ndarray, parents: Sequence[int], path_png: str, n_frames: int = 8,
                 title: Optional[str] = None, names: Optional[Sequence[str]] = None, top_view: bool = True):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    P = np.asarray(positions, dtype=np.float64)
    T = P.shape[0]
    idx = np.linspace(0, T - 1, min(n_frames, T)).round().astype(int)
    rows = 2 if top_view else 1
    fig, axes = plt.subplots(rows, len(idx), figsize=(2.0 * len(idx), 3.2 * rows), squeeze=False)

    def colour(j):
        if names is None:
            return "k"
        n = names[j]
        return "tab:blue" if n.endswith("_L") else "tab:red" if n.endswith("_R") else "k"

    lo, hi = P.min((0, 1)), P.max((0, 1))
    for c, t in enumerate(idx):
        ax = axes[0, c]
        # front view seen from +Z: image right = -X would be a mirror; we draw x increasing to the LEFT so the
        # picture is what a camera in front of the character sees (character's left on the image right).
        for j, p in enumerate(parents):
            if p >= 0:
                ax.plot([-P[t, p, 0], -P[t, j, 0]], [P[t, p, 1], P[t, j, 1]], color=colour(j), lw=2)
        ax.scatter(-P[t, :, 0], P[t, :, 1], s=4, c="k")
        cx = P[t, 0, 0]
        ax.set_xlim(-cx - 1.0, -cx + 1.0)
        ax.set_ylim(min(lo[1], 0) - 0.05, max(hi[1], 1.9))
        ax.set_aspect("equal")
        ax.axhline(0, color="0.7", lw=0.5)
        ax.set_title(f"t={t}", fontsize=8)
        ax.set_xticks([]), ax.set_yticks([])
        if top_view:
            ax = axes[1, c]
            ax.plot(P[:, 0, 0], P[:, 0, 2], color="0.8", lw=1)
            for j, p in enumerate(parents):
                if p >= 0:
                    ax.plot([P[t, p, 0], P[t, j, 0]], [P[t, p, 2], P[t, j, 2]], color=colour(j), lw=2)
            ax.set_xlim(lo[0] - 0.3, hi[0] + 0.3)
            ax.set_ylim(lo[2] - 0.3, hi[2] + 0.3)
            ax.set_aspect("equal")
            ax.set_xlabel("x", fontsize=7), ax.set_ylabel("z", fontsize=7)
            ax.tick_params(labelsize=6)
    if title:
        fig.suptitle(title + "  (front: seen from +Z; top: x right, z up; blue=_L red=_R)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path_png, dpi=80)
    plt.close(fig)


def _joint_panels(names: Sequence[str], joints: Sequence[str], path_png: str, panel_width: float, ylabel: str,
                  title: Optional[str], draw):
    """One panel per named joint (shared y axis, time in s), `draw(ax, joint_index)` fills each; saved as PNG.
    The one place for the layout of render_traces and render_edit_traces."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(joints), figsize=(panel_width * len(joints), 2.6), squeeze=False, sharey=True)
    for ax, name in zip(axes[0], joints):
        if name not in names:
            raise ValueError("unknown joint %r (the motion has %s)" % (name, ", ".join(names)))
        draw(ax, list(names).index(name))
        ax.set_title(name, fontsize=8)
        ax.set_xlabel("s", fontsize=7)
        ax.tick_params(labelsize=6)
    axes[0, 0].set_ylabel(ylabel, fontsize=7)
    axes[0, 0].legend(fontsize=6)
    if title:
        fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path_png, dpi=80)
    plt.close(fig)


def render_traces(positions: np.ndarray, names: Sequence[str], joints: Sequence[str], path_png: str, fps: float,
                  title: Optional[str] = None):
    """Root-relative x, y, z of the named joints against time (s), one panel per joint: shows waving and
    stepping that a strip of 8 frames cannot (a wave period is ~10 frames)."""
    P = np.asarray(positions, dtype=np.float64)
    t = np.arange(P.shape[0]) / fps

    def draw(ax, j):
        rel = P[:, j] - P[:, 0]
        for k, (axis, col) in enumerate(zip("xyz", ("tab:red", "tab:green", "tab:blue"))):
            ax.plot(t, 100 * (rel[:, k] - rel[:, k].mean()), color=col, lw=1, label=axis)

    _joint_panels(names, joints, path_png, 3.2, "root-relative, minus mean (cm)", title, draw)


def render_edit_traces(before: np.ndarray, after: np.ndarray, names: Sequence[str], joints: Sequence[str],
                       path_png: str, fps: float, title: Optional[str] = None, labels=("unedited", "edited")):
    """Before / after an edit (the paper's Fig. 4 as joint traces): per joint, its root-relative trajectory
    along the unedited motion's largest-variance axis, both motions on the same axes (cm against s)."""
    def draw(ax, j):
        rel0 = before[:, j] - before[:, 0]
        rel1 = after[:, j] - after[:, 0]
        _, v = np.linalg.eigh(np.cov((rel0 - rel0.mean(0)).T))
        axis = v[:, -1]
        for rel, lab, col in ((rel0, labels[0], "0.5"), (rel1, labels[1], "tab:red")):
            sig = (rel - rel0.mean(0)) @ axis
            ax.plot(np.arange(len(sig)) / fps, 100 * sig, color=col, lw=1.2, label=lab)

    _joint_panels(names, joints, path_png, 3.4, "root-relative, main axis (cm)", title, draw)


def _positions(m):
    return np.asarray(m["positions"], dtype=np.float64).reshape(m["n_frames"], len(m["joints"]), 3)


def main(argv=None):
    """Render a motion written by `bpc generate --json` to a PNG strip (or, with --trace, joint traces; with
    --before, the traces of an unedited motion and of this one on the same axes):
        PYTHONPATH=tools /usr/bin/python3 -m bpc_ref.render motion.json out.png [--title TEXT] [--frames 8]
            [--trace Hand_L,Hand_R [--before unedited.json]]"""
    import argparse
    import json
    ap = argparse.ArgumentParser(description=main.__doc__)
    ap.add_argument("motion_json")
    ap.add_argument("png")
    ap.add_argument("--title", default=None)
    ap.add_argument("--frames", type=int, default=8)
    ap.add_argument("--trace", default=None, help="comma-separated joints: plot their traces instead of a strip")
    ap.add_argument("--before", default=None, help="with --trace: the unedited motion's JSON, drawn underneath")
    args = ap.parse_args(argv)
    with open(args.motion_json) as f:
        m = json.load(f)
    if args.before:
        if not args.trace:
            ap.error("--before needs --trace")
        with open(args.before) as f:
            b = json.load(f)
        render_edit_traces(_positions(b), _positions(m), m["joints"], args.trace.split(","), args.png, float(m["fps"]),
                           title=args.title)
        return
    if args.trace:
        P = np.asarray(m["positions"], dtype=np.float64).reshape(m["n_frames"], len(m["joints"]), 3)
        render_traces(P, m["joints"], args.trace.split(","), args.png, float(m["fps"]), title=args.title)
        return
    render_strip(np.asarray(m["positions"], dtype=np.float64).reshape(m["n_frames"], len(m["joints"]), 3),
                 m["parents"], args.png, n_frames=args.frames, title=args.title, names=m["joints"])


if __name__ == "__main__":
    main()
