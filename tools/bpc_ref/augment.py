"""Phase-edit augmentation for Stage II (the Phase ControlNet): training targets whose phase differs from what
the caption implies, with the change confined to one body part (or the legs / arms pair).

The ControlNet learns to follow the phase only if the phase carries information that the text does not. With
templated captions ("a person waves with the right hand") each clip's own phase is predictable from its
caption, so a ControlNet trained on (caption, own phase, own motion) learns to ignore the phase (the first
two shipped ControlNets did). Here each augmented target is a real clip edited in joint space, then turned
back into features with the project's own feature code (features.motion_to_features):

- A x s (amplitude): the part's local joint rotations are scaled about the clip's mean rotation (quaternion
  log / exp: q' = m exp(s log(m^-1 q))); for the legs pair the root's horizontal velocity scales with them
  (longer strides travel further).
- F x f (frequency): the part's rotations are resampled in time (q'(t) = q(f t), slerp); for the legs pair
  the root trajectory is resampled with them (the body travels at the new step rate); the whole clip is
  cropped to the frames that exist (f > 1 gives a shorter clip).
- S + d (shift, cycles): the part moves d of its cycles earlier (at frame t it shows what it did at t + k,
  k = d / its phase advance per frame); the clip is cropped so that no frame is invented.

The edited clip keeps the caption of the original. Its control phase is the *commanded* one: the original
clip's extracted phase with the same edit applied by phase.apply_edits, exactly what a user's edit produces
at inference (`--edit right_arm.A*=1.5` on the phase of a motion). Conditioning on the re-extracted phase of
the edited clip instead ties the control to how well the extractor measures the edit, and the extractor's
frequency estimate follows a time-warp only weakly (docs/results.md, extractor check). The latent of the
edited clip is encoded with the frozen VAE in train.stage_control. Nothing here is committed to git: the
augmented set is derived from the motion data and lives in the run folder.
"""
import math
import random

import numpy as np
import torch

from .features import (features_to_local_rotations, fk, mat_to_quat, motion_to_features, quat_to_mat,
                       recover_root, slerp)
from .skeleton import load_skeleton

PART_GROUPS = {"left_up": ["left_up"], "right_up": ["right_up"], "left_low": ["left_low"],
               "right_low": ["right_low"], "trunk": ["trunk"], "arms": ["left_up", "right_up"],
               "legs": ["left_low", "right_low"]}
MIN_ROWS = 24


# ---- quaternion helpers (w, x, y, z), numpy ------------------------------------------------------------------
def _qmul(a, b):
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw], -1)


def _qconj(q):
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def _qlog(q):
    """Unit quaternion -> rotation vector / 2 (axis * half angle), shortest path."""
    q = np.where(q[..., :1] < 0, -q, q)
    v = q[..., 1:]
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    ang = np.arctan2(n, q[..., :1])
    return np.where(n > 1e-12, v / np.maximum(n, 1e-12) * ang, v)


def _qexp(r):
    n = np.linalg.norm(r, axis=-1, keepdims=True)
    s = np.where(n > 1e-12, np.sin(n) / np.maximum(n, 1e-12), 1.0)
    return np.concatenate([np.cos(n), r * s], -1)


def _yaw_quat(psi):
    """Rotations about +Y by psi [T] as quaternions [T, 4]."""
    return np.stack([np.cos(psi / 2), np.zeros_like(psi), np.sin(psi / 2), np.zeros_like(psi)], -1)


def mean_rotation(q):
    """Sign-aligned normalised average of quaternions [T, 4] -> [4] (good for the spread of one joint)."""
    ref = q[len(q) // 2]
    aligned = np.where((q @ ref)[:, None] < 0, -q, q)
    m = aligned.mean(0)
    return m / np.linalg.norm(m)


def scale_about_mean(q, s):
    """q [T, 4] -> q' with every deviation from the mean rotation scaled by s (geodesically)."""
    m = mean_rotation(q)
    dev = _qlog(_qmul(np.broadcast_to(_qconj(m), q.shape), q))
    return _qmul(np.broadcast_to(m, q.shape), _qexp(s * dev))


def resample_time(q, times):
    """q [T, ..., 4] sampled at fractional frame times [N] (0 <= times <= T - 1) with slerp."""
    t_len = q.shape[0]
    i0 = np.clip(np.floor(times).astype(int), 0, t_len - 1)
    i1 = np.clip(i0 + 1, 0, t_len - 1)
    w = (times - i0).reshape((-1,) + (1,) * (q.ndim - 2))
    return slerp(q[i0], q[i1], np.broadcast_to(w, q[i0].shape[:-1]))


def resample_points(p, times):
    t_len = p.shape[0]
    i0 = np.clip(np.floor(times).astype(int), 0, t_len - 1)
    i1 = np.clip(i0 + 1, 0, t_len - 1)
    w = (times - i0).reshape((-1,) + (1,) * (p.ndim - 1))
    return p[i0] * (1 - w) + p[i1] * w


# ---- a clip in joint space -------------------------------------------------------------------------------------
class JointClip:
    """Root position [T, 3] and local joint rotations as quaternions [T, J, 4] of one clip (unnormalised
    features in); back to features with to_features (same row count as the frames given)."""

    def __init__(self, feats, skel):
        f = torch.as_tensor(np.asarray(feats), dtype=torch.float64)
        psi, root = recover_root(f, skel)
        rots = features_to_local_rotations(f, skel)
        self.skel = skel
        self.root = root.numpy()
        self.heading = psi.numpy()
        self.quat = mat_to_quat(rots.numpy())

    def to_features(self, root, quat):
        """Features of T frames: one extrapolated frame is appended so that T frames give T rows (the
        feature rows use frames t and t + 1)."""
        root = np.concatenate([root, 2 * root[-1:] - root[-2:-1]], 0)
        quat = np.concatenate([quat, quat[-1:]], 0)
        rots = quat_to_mat(quat)
        pos = fk(self.skel, root, rots)
        return motion_to_features(pos, rots, self.skel)


def part_joints(skel, parts):
    return [skel.names.index(j) for p in parts for j in skel.d["body_parts"][p]]


def edit_clip(clip, group, kind, value, part_freq_hz=None, keep_length=False):
    """One augmented clip: (features [T', D], rows kept [start, end) of the original timeline).

    group in PART_GROUPS; kind A (value = scale), F (value = scale), S (value = cycles). part_freq_hz: the
    part's dominant frequency, needed for S (the shift is d / F seconds). keep_length (S only): the part's
    shifted timeline is held at its first / last frame instead of cropping the clip, so that T rows stay T."""
    skel = clip.skel
    joints = part_joints(skel, PART_GROUPS[group])
    trunk = 0 in joints
    # the Hips rotation carries the heading: its edits go through the pelvis tilt in the heading frame (A)
    joints = [j for j in joints if j != 0]
    root, quat = clip.root.copy(), clip.quat.copy()
    t_len = len(root)
    legs = group == "legs"
    if kind == "A":
        for j in joints:
            quat[:, j] = scale_about_mean(quat[:, j], value)
        if trunk:  # pelvis tilt relative to the heading, and the root's vertical bob, scale with the spine
            head = _yaw_quat(clip.heading)
            tilt = _qmul(_qconj(head), quat[:, 0])
            quat[:, 0] = _qmul(head, scale_about_mean(tilt, value))
            root[:, 1] = root[:, 1].mean() + value * (root[:, 1] - root[:, 1].mean())
        if legs:
            d = np.diff(root[:, [0, 2]], axis=0) * value
            root[1:, [0, 2]] = root[:1, [0, 2]] + np.cumsum(d, 0)
        return clip.to_features(root, quat), (0, t_len)
    if kind == "F":
        n = t_len if value <= 1 else int(math.floor((t_len - 1) / value)) + 1
        times = np.arange(n) * value
        quat = quat[:n].copy()
        quat[:, joints] = resample_time(clip.quat[:, joints], times)
        if legs:
            root = resample_points(clip.root, times)
        else:
            root = root[:n]
        return clip.to_features(root, quat), (0, n)
    if kind == "S":
        if not part_freq_hz or part_freq_hz <= 0:
            raise ValueError("shift edit needs the part's frequency")
        k = int(round(value / part_freq_hz * skel.fps))  # frames the part runs ahead (negative: behind)
        if k == 0 or abs(k) > t_len - MIN_ROWS:
            return None, None
        if keep_length:
            quat[:, joints] = clip.quat[np.clip(np.arange(t_len) + k, 0, t_len - 1)][:, joints]
            return clip.to_features(root, quat), (0, t_len)
        if k > 0:   # the part shows at frame t what it did at t + k: keep frames [0, T - k)
            quat = quat[: t_len - k].copy()
            quat[:, joints] = clip.quat[k:, joints]
            return clip.to_features(root[: t_len - k], quat), (0, t_len - k)
        k = -k      # the part shows at frame t what it did at t - k: keep frames [k, T)
        quat = quat[k:].copy()
        quat[:, joints] = clip.quat[: t_len - k, joints]
        return clip.to_features(root[k:], quat), (k, t_len)
    raise ValueError("unknown edit kind %r" % kind)


def random_edit(rng):
    """(group, kind, value): A in [0.4, 1.8], F in [0.5, 1.6], S in +-[0.1, 0.45] cycles (log-uniform scales)."""
    group = rng.choice(list(PART_GROUPS))
    kind = rng.choice(["A", "A", "F", "S"])
    if kind == "A":
        value = math.exp(rng.uniform(math.log(0.4), math.log(1.8)))
    elif kind == "F":
        value = math.exp(rng.uniform(math.log(0.5), math.log(1.6)))
    else:
        value = rng.choice([-1, 1]) * rng.uniform(0.1, 0.45)
    return group, kind, value


def build_augmented(data, extractor, per_clip=2, seed=0, with_offset=False, log=print):
    """Original phases and the augmented set for the clips of a MotionData split.

    Returns (refs, items): refs = the phase manifold of every original clip (list of [T, D]); items = list of
    dicts {src (clip index), group, kind, value, feats (normalised, torch [T', D]), phase (commanded manifold
    [T', D]: the edit applied to the original's phase on the kept frames)}."""
    from .control_metrics import phase_advance_hz
    from .phase import PARTS, apply_edits, manifold
    skel = load_skeleton()
    rng = random.Random(seed)
    refs, out = [], []
    mean, std = data.mean, data.std
    for i, f in enumerate(data.feats):
        with torch.no_grad():
            params = {k: v[0] for k, v in extractor.extract(f[None]).items()}
        refs.append(manifold(params, with_offset))
        raw = f.numpy() * std + mean
        if len(raw) < MIN_ROWS + 4:
            continue
        clip = JointClip(raw, skel)
        for _ in range(per_clip):
            group, kind, value = random_edit(rng)
            rate = None
            if kind == "S":
                rate = float(np.mean([phase_advance_hz(params["A"][:, PARTS.index(p)].numpy(),
                                                       params["S"][:, PARTS.index(p)].numpy(), skel.fps)
                                      for p in PART_GROUPS[group]]))
                if rate < 0.2:  # the part hardly cycles: a shift is not defined
                    continue
            feats, span = edit_clip(clip, group, kind, value, rate)
            if feats is None or len(feats) < MIN_ROWS or not np.isfinite(feats).all():
                continue
            s0, s1 = span
            kept = {k: v[s0:s1] for k, v in params.items()}
            edit = {"part": group, "kind": kind, "value": value, "channel": None, "start": None, "end": None,
                    "blend": 0}
            phase = manifold(apply_edits(kept, [edit], with_offset), with_offset)
            out.append({"src": i, "group": group, "kind": kind, "value": value, "phase": phase.float(),
                        "feats": torch.from_numpy(((feats - mean) / std).astype(np.float32))})
        if log and (i + 1) % 500 == 0:
            log("[augment] %d / %d clips, %d targets" % (i + 1, len(data.feats), len(out)))
    return refs, out
