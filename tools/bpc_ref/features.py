"""HumanML3D-style motion features for the 21-joint bpc skeleton (layout read from data/skeleton.json).

Per feature row t (t = 0..T-2 for T input frames; velocities use frames t and t+1):

  root_rot_vel     [1]      wrap(psi[t+1] - psi[t]), radians per frame (full angle, not HumanML3D's half angle)
  root_lin_vel_xz  [2]      (Ry(psi[t+1])^T (root[t+1] - root[t]))[x, z], metres per frame
  root_height      [1]      root[t].y
  ric              [3*20]   Ry(psi[t])^T (p_j[t] - (root[t].x, 0, root[t].z)), joints 1..20 (y stays absolute)
  rot6d            [6*20]   local rotation of joints 1..20 relative to the parent (world-aligned rest frames)
  local_vel        [3*21]   Ry(psi[t+1])^T (p_j[t+1] - p_j[t]), joints 0..20
  foot_contact     [4]      |p_j[t+1] - p_j[t]|^2 < threshold for Foot_L, Toes_L, Foot_R, Toes_R
  root_rot6d       [6]      Ry(psi[t])^T G_Hips[t] (pelvis tilt relative to the heading frame)

psi[t] is the heading (yaw about +Y) of frame t: facing = cross(+Y, across), across = (r_hip - l_hip) +
(r_shoulder - l_shoulder), psi = atan2(facing.x, facing.z); Ry(psi) maps +Z to the facing direction.
6D = first two columns of the rotation matrix, flattened [r00, r10, r20, r01, r11, r21]; decoding uses
Gram-Schmidt (column 0 normalised, column 1 orthogonalised, column 2 = c0 x c1).

Canonicalisation (``canonicalize``): lowest Foot/Toes y over the clip -> 0; frame-0 root xz -> origin; frame-0
heading -> +Z. ``recover_from_ric`` inverts the root integration like HumanML3D (psi[0] = 0, root xz[0] = 0).
"""
from __future__ import annotations

from typing import Optional, Tuple

import numpy as np
import torch

from .bvh import forward_kinematics, read_bvh, BVHError
from .skeleton import BVH_DROPPED_ROOT, Skeleton, load_skeleton

# ----------------------------------------------------------------------------------------------------------
# quaternions (w, x, y, z), numpy


def mat_to_quat(R: np.ndarray) -> np.ndarray:
    R = np.asarray(R, dtype=np.float64)
    m00, m11, m22 = R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]
    tr = m00 + m11 + m22
    q = np.zeros(R.shape[:-2] + (4,))
    # four branches, pick the numerically best per element
    cand = np.stack([tr, m00, m11, m22], -1)
    k = np.argmax(cand, -1)
    s0 = np.sqrt(np.maximum(1.0 + tr, 1e-12)) * 2
    s1 = np.sqrt(np.maximum(1.0 + m00 - m11 - m22, 1e-12)) * 2
    s2 = np.sqrt(np.maximum(1.0 - m00 + m11 - m22, 1e-12)) * 2
    s3 = np.sqrt(np.maximum(1.0 - m00 - m11 + m22, 1e-12)) * 2
    q0 = np.stack([0.25 * s0, (R[..., 2, 1] - R[..., 1, 2]) / s0, (R[..., 0, 2] - R[..., 2, 0]) / s0,
                   (R[..., 1, 0] - R[..., 0, 1]) / s0], -1)
    q1 = np.stack([(R[..., 2, 1] - R[..., 1, 2]) / s1, 0.25 * s1, (R[..., 0, 1] + R[..., 1, 0]) / s1,
                   (R[..., 0, 2] + R[..., 2, 0]) / s1], -1)
    q2 = np.stack([(R[..., 0, 2] - R[..., 2, 0]) / s2, (R[..., 0, 1] + R[..., 1, 0]) / s2, 0.25 * s2,
                   (R[..., 1, 2] + R[..., 2, 1]) / s2], -1)
    q3 = np.stack([(R[..., 1, 0] - R[..., 0, 1]) / s3, (R[..., 0, 2] + R[..., 2, 0]) / s3,
                   (R[..., 1, 2] + R[..., 2, 1]) / s3, 0.25 * s3], -1)
    for i, qi in enumerate((q0, q1, q2, q3)):
        q = np.where((k == i)[..., None], qi, q)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def quat_to_mat(q: np.ndarray) -> np.ndarray:
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack([
        1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
        2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
        2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1).reshape(q.shape[:-1] + (3, 3))


def slerp(q0: np.ndarray, q1: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Shortest-path slerp; t broadcasts against q[..., 0]."""
    d = np.sum(q0 * q1, -1, keepdims=True)
    q1 = np.where(d < 0, -q1, q1)
    d = np.abs(d).clip(max=1.0)
    t = np.asarray(t)[..., None]
    theta = np.arccos(d)
    s = np.sin(theta)
    small = s < 1e-6
    w0 = np.where(small, 1 - t, np.sin((1 - t) * theta) / np.where(small, 1, s))
    w1 = np.where(small, t, np.sin(t * theta) / np.where(small, 1, s))
    q = w0 * q0 + w1 * q1
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def rot_y(angle) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    o, z = np.ones_like(c), np.zeros_like(c)
    return np.stack([c, z, s, z, o, z, -s, z, c], -1).reshape(np.shape(angle) + (3, 3))


def mat_to_6d(R):
    """[..., 3, 3] -> [..., 6] = [r00, r10, r20, r01, r11, r21] (first two columns). numpy or torch."""
    return R[..., :, :2].transpose(-1, -2).reshape(R.shape[:-2] + (6,)) if isinstance(R, torch.Tensor) \
        else np.swapaxes(R[..., :, :2], -1, -2).reshape(R.shape[:-2] + (6,))


def rot6d_to_mat(d6: torch.Tensor) -> torch.Tensor:
    """[..., 6] -> [..., 3, 3] by Gram-Schmidt (torch)."""
    a1, a2 = d6[..., 0:3], d6[..., 3:6]
    b1 = torch.nn.functional.normalize(a1, dim=-1)
    b2 = torch.nn.functional.normalize(a2 - (b1 * a2).sum(-1, keepdim=True) * b1, dim=-1)
    b3 = torch.cross(b1, b2, dim=-1)
    return torch.stack([b1, b2, b3], -1)


# ----------------------------------------------------------------------------------------------------------
# loading a BVH into the feature skeleton at 20 fps


def resample(pos_root: np.ndarray, quats: np.ndarray, src_fps: float, dst_fps: float):
    """Linear interpolation for the root position [T,3], slerp for quaternions [T,J,4]."""
    T = pos_root.shape[0]
    dur = (T - 1) / src_fps
    n = int(np.floor(dur * dst_fps + 1e-6)) + 1
    s = np.arange(n) * (src_fps / dst_fps)
    i0 = np.clip(np.floor(s + 1e-9).astype(int), 0, T - 1)
    i1 = np.clip(i0 + 1, 0, T - 1)
    w = s - i0
    root = pos_root[i0] * (1 - w)[:, None] + pos_root[i1] * w[:, None]
    q = slerp(quats[i0], quats[i1], np.repeat(w[:, None], quats.shape[1], 1))
    return root, q


def load_bvh_motion(path: str, skel: Optional[Skeleton] = None):
    """Read a Bandai BVH -> (positions [T,21,3] m, local rotations [T,21,3,3], offsets [21,3] m) at skel.fps.

    Rotations are in the world-aligned rest frames of skeleton.json (joint 0 = global Hips rotation).
    Positions are FK of the resampled rotations with this file's own offsets (so they are consistent).
    """
    skel = skel or load_skeleton()
    b = read_bvh(path)
    if b.names[0] == BVH_DROPPED_ROOT:
        names = b.names[1:]
        drop = 1
    else:
        names, drop = b.names, 0
    if names != skel.names:
        raise BVHError(f"{path}: joints {b.names} do not match the skeleton {skel.names}")
    if b.n_frames < 2:
        raise BVHError(f"{path}: only {b.n_frames} frames")
    trans, rots = b.local_transforms()
    trans = trans / 100.0
    A = skel.bind
    if drop:  # fold the (static in practice) joint_Root transform into Hips
        G0, t0 = rots[:, 0], trans[:, 0]
        hips_rot = G0 @ rots[:, 1]
        hips_pos = t0 + np.einsum("tab,tb->ta", G0, trans[:, 1])
        rots = rots[:, 1:].copy()
        trans = trans[:, 1:].copy()
        rots[:, 0] = hips_rot
        trans[:, 0] = hips_pos
    par = skel.parents
    R = np.empty_like(rots)
    R[:, 0] = rots[:, 0] @ A[0].T
    for j in range(1, len(par)):
        R[:, j] = A[par[j]] @ rots[:, j] @ A[j].T
    offs = np.zeros((len(par), 3))
    for j in range(1, len(par)):
        offs[j] = A[par[j]] @ np.median(trans[:, j], axis=0)
    root, q = resample(trans[:, 0], mat_to_quat(R), b.fps, skel.fps)
    R = quat_to_mat(q)
    local_t = np.repeat(offs[None], len(root), 0)
    local_t[:, 0] = root
    pos, _ = forward_kinematics(par, local_t, R)
    return pos, R, offs


def fk(skel: Skeleton, root_pos: np.ndarray, local_rots: np.ndarray, offsets: Optional[np.ndarray] = None):
    """Positions [T,21,3] from the root position [T,3] and local rotations [T,21,3,3] (skeleton offsets)."""
    offs = skel.offsets if offsets is None else offsets
    t = np.repeat(np.asarray(offs, dtype=np.float64)[None], len(root_pos), 0)
    t[:, 0] = root_pos
    return forward_kinematics(skel.parents, t, local_rots)[0]


def mirror_motion(pos: np.ndarray, rots: np.ndarray, skel: Optional[Skeleton] = None):
    """Reflect across x = 0: positions swap L/R and negate x; rotations R -> M R[swap] M."""
    skel = skel or load_skeleton()
    mj = skel.mirror
    M = np.diag([-1.0, 1.0, 1.0])
    return pos[:, mj] * np.array([-1.0, 1.0, 1.0]), M @ rots[:, mj] @ M


def mirror_features(feat, skel: Optional[Skeleton] = None):
    """Mirror a feature array [..., D] with the permutation and signs of skeleton.json (numpy or torch)."""
    skel = skel or load_skeleton()
    perm, sign = skel.feature_mirror_perm, skel.feature_mirror_sign
    if isinstance(feat, torch.Tensor):
        return feat[..., torch.as_tensor(perm)] * torch.as_tensor(sign, dtype=feat.dtype, device=feat.device)
    return feat[..., perm] * sign.astype(feat.dtype)


def heading(pos: np.ndarray, skel: Skeleton) -> np.ndarray:
    """Yaw psi [T] of the facing direction computed from the across vector."""
    r_hip, l_hip, r_sh, l_sh = skel.face_joints
    across = (pos[:, r_hip] - pos[:, l_hip]) + (pos[:, r_sh] - pos[:, l_sh])
    fwd = np.cross(np.array([0.0, 1.0, 0.0]), across)
    return np.arctan2(fwd[:, 0], fwd[:, 2])


def canonicalize(pos: np.ndarray, rots: np.ndarray, skel: Optional[Skeleton] = None):
    """Floor (lowest foot/toe y over the clip -> 0), frame-0 root xz -> origin, frame-0 facing -> +Z."""
    skel = skel or load_skeleton()
    pos = pos.copy()
    pos[..., 1] -= pos[:, skel.contact_joints, 1].min()
    pos[..., [0, 2]] -= pos[0:1, 0:1, [0, 2]]
    psi0 = heading(pos[:1], skel)[0]
    Rinv = rot_y(-psi0)
    pos = pos @ Rinv.T
    rots = rots.copy()
    rots[:, 0] = Rinv @ rots[:, 0]
    return pos, rots


def motion_to_features(pos: np.ndarray, rots: np.ndarray, skel: Optional[Skeleton] = None,
                       canonical: bool = True) -> np.ndarray:
    """positions [T,21,3] (m), local rotations [T,21,3,3] (joint 0 global) -> features [T-1, D] float32."""
    skel = skel or load_skeleton()
    if pos.shape[0] < 2:
        raise ValueError("need at least 2 frames")
    if canonical:
        pos, rots = canonicalize(pos, rots, skel)
    g = skel.groups
    T, J = pos.shape[:2]
    psi = heading(pos, skel)
    Hinv = np.swapaxes(rot_y(psi), -1, -2)                       # [T,3,3] world -> root frame
    root = pos[:, 0]
    F = np.zeros((T - 1, skel.feature_dim))
    dpsi = np.diff(psi)
    F[:, g["root_rot_vel"]] = ((dpsi + np.pi) % (2 * np.pi) - np.pi)[:, None]
    vel = np.einsum("tab,tb->ta", Hinv[1:], root[1:] - root[:-1])
    F[:, g["root_lin_vel_xz"]] = vel[:, [0, 2]]
    F[:, g["root_height"]] = root[:-1, 1:2]
    rel = pos - root[:, None] * np.array([1.0, 0.0, 1.0])
    ric = np.einsum("tab,tjb->tja", Hinv, rel)[:, 1:]
    F[:, g["ric"]] = ric[:-1].reshape(T - 1, -1)
    F[:, g["rot6d"]] = mat_to_6d(rots[:-1, 1:]).reshape(T - 1, -1)
    lv = np.einsum("tab,tjb->tja", Hinv[1:], pos[1:] - pos[:-1])
    F[:, g["local_vel"]] = lv.reshape(T - 1, -1)
    d2 = np.sum((pos[1:, skel.contact_joints] - pos[:-1, skel.contact_joints]) ** 2, -1)
    F[:, g["foot_contact"]] = (d2 < skel.contact_threshold).astype(np.float64)
    F[:, g["root_rot6d"]] = mat_to_6d(Hinv[:-1] @ rots[:-1, 0])
    return F.astype(np.float32)


# ----------------------------------------------------------------------------------------------------------
# inverse: features -> positions / rotations (torch; numpy in -> numpy out)


def _as_torch(x):
    if isinstance(x, torch.Tensor):
        return x, False
    return torch.as_tensor(np.asarray(x), dtype=torch.float64), True


def _rot_y_t(a: torch.Tensor) -> torch.Tensor:
    c, s = torch.cos(a), torch.sin(a)
    o, z = torch.ones_like(c), torch.zeros_like(c)
    return torch.stack([c, z, s, z, o, z, -s, z, c], -1).reshape(a.shape + (3, 3))


def recover_root(features, skel: Optional[Skeleton] = None) -> Tuple[torch.Tensor, torch.Tensor]:
    """features [..., T, D] (unnormalised, torch) -> (psi [..., T], root position [..., T, 3])."""
    skel = skel or load_skeleton()
    g = skel.groups
    f = features
    rv = f[..., g["root_rot_vel"]][..., 0]
    psi = torch.zeros_like(rv)
    psi[..., 1:] = torch.cumsum(rv[..., :-1], -1)
    H = _rot_y_t(psi)
    v = torch.zeros(f.shape[:-1] + (3,), dtype=f.dtype, device=f.device)
    v[..., 1:, 0] = f[..., :-1, g["root_lin_vel_xz"].start]
    v[..., 1:, 2] = f[..., :-1, g["root_lin_vel_xz"].start + 1]
    v = (H @ v[..., None])[..., 0]
    root = torch.cumsum(v, -2)
    root[..., 1] = f[..., g["root_height"].start]
    return psi, root


def recover_from_ric(features, skel: Optional[Skeleton] = None):
    """features [..., T, D] (unnormalised) -> global joint positions [..., T, 21, 3] (HumanML3D style)."""
    skel = skel or load_skeleton()
    f, was_np = _as_torch(features)
    psi, root = recover_root(f, skel)
    ric = f[..., skel.groups["ric"]].reshape(f.shape[:-1] + (skel.n_joints - 1, 3))
    H = _rot_y_t(psi)[..., None, :, :]
    pos = (H @ ric[..., None])[..., 0]
    pos = pos + (root * torch.tensor([1.0, 0.0, 1.0], dtype=f.dtype, device=f.device))[..., None, :]
    out = torch.cat([root[..., None, :], pos], -2)
    return out.numpy() if was_np else out


def features_to_local_rotations(features, skel: Optional[Skeleton] = None):
    """features [..., T, D] -> local rotations [..., T, 21, 3, 3]; joint 0 = Ry(psi) @ root_rot6d (global)."""
    skel = skel or load_skeleton()
    f, was_np = _as_torch(features)
    psi, _ = recover_root(f, skel)
    R = rot6d_to_mat(f[..., skel.groups["rot6d"]].reshape(f.shape[:-1] + (skel.n_joints - 1, 6)))
    R0 = _rot_y_t(psi) @ rot6d_to_mat(f[..., skel.groups["root_rot6d"]])
    out = torch.cat([R0[..., None, :, :], R], -3)
    return out.numpy() if was_np else out


def joint_positions_from_features(feat_unnormalised, skel: Optional[Skeleton] = None):
    """Alias of recover_from_ric for training/eval code."""
    return recover_from_ric(feat_unnormalised, skel)
