"""Reference of the kinematic body-part edits (C++ include/bpc/skeleton/part_edit.hpp, skel::apply_part_edit):
a phase edit applied to a motion's features in joint space (docs/pipeline.md, "Edit modes").

    A x g: each edited joint's deviation from its mean rotation scaled by g: q' = m exp(g log(m^-1 q))
    F x f: the joints on a retimed clock, tau(t) = tau(t - 1) + rate(t) (slerp between frames)
    S + k: the joints show at frame t what they did at t + k frames
Beyond the clip the clock continues by whole periods (the period refined to where the rotations repeat at the
clip's ends), or holds at the end frame. Joint 0 takes part through its tilt (root_rot6d) and the root height;
with root_follows the root's horizontal velocity follows (both legs). Unedited joints keep their feature
values; the moved joints' ric / local_vel get the FK change added. A whole-body F / S retimes every row.

Golden case pipeline_part_edit (golden_pipeline.py) -> tests/test_part_edit.cpp, PartEdit.MatchesPython.
"""
from dataclasses import dataclass, field
from typing import List, Optional

import numpy as np
import torch

from .features import features_to_local_rotations, fk, mat_to_6d, mat_to_quat, quat_to_mat, recover_root, rot_y, \
    rot6d_to_mat, slerp


@dataclass
class PartEdit:
    joints: List[int]
    kind: str = "A"               # 'A' gain, 'F' clock rate, 'S' frames
    value: float = 1.0
    weight: Optional[np.ndarray] = None  # [T] in [0, 1], None = 1 everywhere
    root_follows: bool = False
    period: float = 0.0           # frames per cycle (<= 0: hold the ends)


def _qmul(a, b):
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw])


def _qconj(q):
    return np.array([q[0], -q[1], -q[2], -q[3]])


def _qlog(q):
    if q[0] < 0:
        q = -q
    v = q[1:]
    n = np.linalg.norm(v)
    return v * (np.arctan2(n, q[0]) / n) if n > 1e-12 else v


def _qexp(r):
    n = np.linalg.norm(r)
    s = np.sin(n) / n if n > 1e-12 else 1.0
    return np.array([np.cos(n), r[0] * s, r[1] * s, r[2] * s])


def mean_rotation(q):
    """Sign-aligned normalised mean of unit quaternions [T, 4] (w, x, y, z)."""
    ref = q[len(q) // 2]
    m = np.zeros(4)
    for x in q:
        m += (-1.0 if np.dot(x, ref) < 0 else 1.0) * x
    n = np.linalg.norm(m)
    return m / n if n > 1e-12 else ref


def refine_period(rot, joints, p0):
    """The whole period in [0.75 p0, 1.25 p0] at which the joints' rotations [T, J, 3, 3] best repeat at both
    ends of the clip (first / last few frames against one period later / earlier); p0 when none fits."""
    T = rot.shape[0]
    w = max(1, min(5, T // 8))
    lo, hi = max(2, int(np.floor(0.75 * p0))), min(T - 1 - w, int(np.ceil(1.25 * p0)))

    def dist(a, b):
        return float(sum(((rot[a, j] - rot[b, j]) ** 2).sum() for j in joints))

    best, best_cost = p0, np.inf
    for P in range(lo, hi + 1):
        cost = sum(dist(T - 1 - k, T - 1 - k - P) + dist(k, k + P) for k in range(w))
        if cost < best_cost:
            best, best_cost = P, cost
    return float(best)


def edit_clock(e: PartEdit, T: int):
    """Source time tau [T] of an F / S edit, mapped into [0, T - 1] (periodically, or held at the ends)."""
    w = np.ones(T) if e.weight is None else np.asarray(e.weight, dtype=np.float64)
    tau = np.zeros(T)
    if e.kind == "F":
        for t in range(1, T):
            tau[t] = tau[t - 1] + 1.0 + w[t] * (e.value - 1.0)
    else:
        tau = np.arange(T) + w * e.value
    last = T - 1.0
    periodic = 2 <= e.period <= last
    for t in range(T):
        x = tau[t]
        if periodic:
            if x > last:
                x -= e.period * np.ceil((x - last) / e.period)
            if x < 0:
                x += e.period * np.ceil(-x / e.period)
        tau[t] = min(max(x, 0.0), last)
    return tau


def resample_rows(f, skel, tau, rate):
    """Feature rows sampled at fractional times (linear; contacts from the nearer row; velocities x rate)."""
    T = f.shape[0]
    out = np.empty_like(f)
    fc = skel.groups["foot_contact"]
    vel = np.concatenate([np.arange(skel.groups[g].start, skel.groups[g].stop)
                          for g in ("root_rot_vel", "root_lin_vel_xz", "local_vel")])
    for t in range(T):
        i0 = int(np.floor(tau[t]))
        i1 = min(i0 + 1, T - 1)
        a = tau[t] - i0
        out[t] = (1 - a) * f[i0] + a * f[i1]
        out[t, fc] = f[i0, fc] if a < 0.5 else f[i1, fc]
        out[t, vel] *= rate[t]
    return out


def apply_part_edit(features, skel, e: PartEdit):
    """The features [T, D] (float64) of `features` with edit `e` applied (module docstring)."""
    f0 = np.asarray(features, dtype=np.float64)
    T, J = f0.shape[0], skel.n_joints
    edited = sorted(set(e.joints))
    w = np.ones(T) if e.weight is None else np.asarray(e.weight, dtype=np.float64)
    gain = 1.0 + w * (e.value - 1.0)
    pelvis = 0 in edited
    if e.kind != "A" and len(edited) == J:  # the whole body: every row retimed
        return resample_rows(f0, skel, edit_clock(e, T), gain if e.kind == "F" else np.ones(T))
    g = skel.groups
    c_rv, c_lv, c_h = g["root_rot_vel"].start, g["root_lin_vel_xz"].start, g["root_height"].start
    c_ric, c_r6, c_vel = g["ric"].start, g["rot6d"].start, g["local_vel"].start
    c_fc, c_r0 = g["foot_contact"].start, g["root_rot6d"].start
    ft = torch.from_numpy(f0)
    psi = recover_root(ft, skel)[0].numpy()
    rot = features_to_local_rotations(ft, skel).numpy()  # [T, J, 3, 3]
    tilt = rot6d_to_mat(ft[:, c_r0:c_r0 + 6]).numpy()
    rot_new, tilt_new = rot.copy(), tilt.copy()
    height = f0[:, c_h].copy()
    height_new = height.copy()
    f = f0.copy()
    tau, rate = None, np.ones(T)
    if e.kind != "A":
        limb = [j for j in edited if j != 0]  # the period is refined on joints with local rotations
        period = refine_period(rot, limb, e.period) if e.period >= 2 and limb else e.period
        tau = edit_clock(PartEdit(e.joints, e.kind, e.value, e.weight, e.root_follows, period), T)
        if e.kind == "F":
            rate = gain

    def lerp_at(x):  # x [T, ...] sampled at tau
        i0 = np.floor(tau).astype(int)
        i1 = np.minimum(i0 + 1, T - 1)
        a = (tau - i0).reshape((T,) + (1,) * (x.ndim - 1))
        return (1 - a) * x[i0] + a * x[i1]

    for j in edited:
        q = mat_to_quat(tilt if j == 0 else rot[:, j])
        if e.kind == "A":
            m = mean_rotation(q)
            mi = _qconj(m)
            qn = np.stack([_qmul(m, _qexp(gain[t] * _qlog(_qmul(mi, q[t])))) for t in range(T)])
        else:
            i0 = np.floor(tau).astype(int)
            qn = slerp(q[i0], q[np.minimum(i0 + 1, T - 1)], tau - i0)
        if j == 0:
            tilt_new = quat_to_mat(qn)
        else:
            rot_new[:, j] = quat_to_mat(qn)
    if pelvis:  # the pelvis bob goes with the trunk
        height_new = height.mean() + gain * (height - height.mean()) if e.kind == "A" else lerp_at(height)
    dlin = np.zeros((T, 2))
    if e.root_follows:
        v0 = f0[:, c_lv:c_lv + 2]
        v1 = v0 * gain[:, None] if e.kind == "A" else rate[:, None] * lerp_at(v0)
        dlin = v1 - v0
        f[:, c_lv:c_lv + 2] = v1
    H = rot_y(psi)  # [T, 3, 3]
    if pelvis:
        rot_new[:, 0] = H @ tilt_new
    zero = np.zeros(T)
    p0 = fk(skel, np.stack([zero, height, zero], -1), rot)
    p1 = fk(skel, np.stack([zero, height_new, zero], -1), rot_new)
    moved = [bool(np.any(p1[:, j] != p0[:, j])) for j in range(J)]
    d = p1 - p0
    d_next = np.concatenate([d[1:], (2 * d[-1] - d[-2])[None]], 0)  # one frame on, extrapolated at the end
    psi1 = np.concatenate([psi[1:], [psi[-1] + f0[-1, c_rv]]])
    hinv, hinv1 = np.transpose(H, (0, 2, 1)), np.transpose(rot_y(psi1), (0, 2, 1))
    f[:, c_h] = height_new
    for j in edited:
        if j == 0:
            f[:, c_r0:c_r0 + 6] = mat_to_6d(tilt_new)
        else:
            f[:, c_r6 + 6 * (j - 1):c_r6 + 6 * j] = mat_to_6d(rot_new[:, j])
    for j in range(J):
        if not moved[j] and not e.root_follows:
            continue
        if j > 0:
            f[:, c_ric + 3 * (j - 1):c_ric + 3 * j] += (hinv @ d[:, j, :, None])[..., 0]
        v = (hinv1 @ (d_next[:, j] - d[:, j])[..., None])[..., 0]
        v[:, 0] += dlin[:, 0]
        v[:, 2] += dlin[:, 1]
        f[:, c_vel + 3 * j:c_vel + 3 * j + 3] += v
    if e.kind != "A":  # an edited foot's contact flags follow its clock (the nearer source frame)
        src = np.minimum(np.floor(tau + 0.5).astype(int), T - 1)
        for c, jc in enumerate(skel.contact_joints):
            if jc in edited:
                f[:, c_fc + c] = f0[src, c_fc + c]
    return f
