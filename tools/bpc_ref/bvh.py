"""Minimal BVH reader and forward kinematics (reference implementation).

Conventions (checked against the Bandai-Namco files by FK):
- Every joint carries ``CHANNELS`` in the order given by the file; rotations are Euler angles in degrees.
  For a channel order ``Zrotation Xrotation Yrotation`` the local rotation is ``R = Rz @ Rx @ Ry`` acting on
  column vectors (intrinsic, in listed order), i.e. the standard BVH convention.
- FK: ``p_child = p_parent + G_parent @ t_child`` and ``G_child = G_parent @ R_child`` where ``t_child`` is the
  child's position channels when present (otherwise its OFFSET) and ``G`` the global rotation.

Errors name the file and the line number.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import List, Optional

import numpy as np


class BVHError(ValueError):
    """Malformed or unsupported BVH file (the message names the file and the line)."""


@dataclass
class BVH:
    path: str
    names: List[str]
    parents: List[int]                 # -1 for the root
    offsets: np.ndarray                # [J, 3] as written in the file (file units)
    channels: List[List[str]]          # per joint, e.g. ["Xposition", ..., "Yrotation"]
    frame_time: float
    motion: np.ndarray                 # [T, sum(channels)] raw channel values (float64)
    channel_start: List[int] = field(default_factory=list)

    @property
    def n_frames(self) -> int:
        return self.motion.shape[0]

    @property
    def fps(self) -> float:
        return 1.0 / self.frame_time

    def joint_index(self, name: str) -> int:
        return self.names.index(name)

    def local_transforms(self):
        """Return (translations [T,J,3], rotations [T,J,3,3]) in file units.

        Translation = position channels if the joint has them, else its OFFSET.
        """
        T, J = self.n_frames, len(self.names)
        trans = np.repeat(self.offsets[None].astype(np.float64), T, axis=0)
        rots = np.repeat(np.eye(3)[None, None], T, axis=0).repeat(J, axis=1)
        for j, chs in enumerate(self.channels):
            s = self.channel_start[j]
            rot_axes = []
            rot_vals = []
            for k, ch in enumerate(chs):
                v = self.motion[:, s + k]
                axis = ch[0].upper()
                if ch.endswith("position"):
                    trans[:, j, "XYZ".index(axis)] = v
                elif ch.endswith("rotation"):
                    rot_axes.append(axis)
                    rot_vals.append(v)
                else:
                    raise BVHError(f"{self.path}: unknown channel {ch!r} on joint {self.names[j]}")
            if rot_axes:
                rots[:, j] = euler_to_matrix(np.stack(rot_vals, -1), "".join(rot_axes), degrees=True)
        return trans, rots


def _axis_rot(angle: np.ndarray, axis: str) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    o, z = np.ones_like(c), np.zeros_like(c)
    if axis == "X":
        m = [o, z, z, z, c, -s, z, s, c]
    elif axis == "Y":
        m = [c, z, s, z, o, z, -s, z, c]
    elif axis == "Z":
        m = [c, -s, z, s, c, z, z, z, o]
    else:
        raise ValueError(f"bad axis {axis!r}")
    return np.stack(m, -1).reshape(angle.shape + (3, 3))


def euler_to_matrix(angles: np.ndarray, order: str, degrees: bool = True) -> np.ndarray:
    """angles [..., n] for axes ``order`` (e.g. "ZXY") -> R = R_order[0] @ R_order[1] @ ... (column vectors)."""
    a = np.deg2rad(angles) if degrees else np.asarray(angles)
    R = None
    for i, ax in enumerate(order):
        Ri = _axis_rot(a[..., i], ax)
        R = Ri if R is None else R @ Ri
    return R


def matrix_to_euler_zxy(R: np.ndarray, degrees: bool = True) -> np.ndarray:
    """Inverse of euler_to_matrix(.., "ZXY"): returns [..., 3] = (z, x, y) angles."""
    # R = Rz Rx Ry: R[2,1] = sin(x); R[0,1] = -sin z cos x; R[1,1] = cos z cos x;
    # R[2,0] = -cos x sin y; R[2,2] = cos x cos y
    x = np.arcsin(np.clip(R[..., 2, 1], -1.0, 1.0))
    z = np.arctan2(-R[..., 0, 1], R[..., 1, 1])
    y = np.arctan2(-R[..., 2, 0], R[..., 2, 2])
    out = np.stack([z, x, y], -1)
    return np.rad2deg(out) if degrees else out


def forward_kinematics(parents, trans: np.ndarray, rots: np.ndarray):
    """trans [T,J,3] local translations, rots [T,J,3,3] local rotations -> (positions [T,J,3], global rots).

    Joints must be topologically ordered (parent index < child index).
    """
    T, J = trans.shape[:2]
    pos = np.zeros((T, J, 3))
    glob = np.zeros((T, J, 3, 3))
    for j, p in enumerate(parents):
        if p < 0:
            pos[:, j] = trans[:, j]
            glob[:, j] = rots[:, j]
        else:
            if p >= j:
                raise ValueError("joints must be ordered parents first")
            pos[:, j] = pos[:, p] + np.einsum("tab,tb->ta", glob[:, p], trans[:, j])
            glob[:, j] = glob[:, p] @ rots[:, j]
    return pos, glob


def read_bvh(path: str) -> BVH:
    """Parse a BVH file. Raises FileNotFoundError or BVHError (naming file and line)."""
    try:
        with open(path, "r") as f:
            lines = f.read().splitlines()
    except FileNotFoundError:
        raise FileNotFoundError(f"BVH file not found: {path}") from None

    names: List[str] = []
    parents: List[int] = []
    offsets: List[List[float]] = []
    channels: List[List[str]] = []
    stack: List[int] = []
    pending: Optional[int] = None   # joint whose '{' we expect
    in_end_site = 0
    i = 0
    n = len(lines)

    def err(msg: str, ln: int):
        raise BVHError(f"{path}:{ln + 1}: {msg}: {lines[ln].strip()!r}" if ln < n else f"{path}: {msg}")

    while i < n and not lines[i].strip():
        i += 1
    if i >= n or lines[i].strip() != "HIERARCHY":
        err("expected HIERARCHY", min(i, n - 1) if n else 0)
    i += 1
    while i < n:
        tok = lines[i].split()
        if not tok:
            i += 1
            continue
        key = tok[0]
        if key in ("ROOT", "JOINT"):
            if len(tok) < 2:
                err("joint without name", i)
            if key == "ROOT" and names:
                err("only one ROOT is supported", i)
            names.append(tok[1])
            parents.append(stack[-1] if stack else -1)
            offsets.append([0.0, 0.0, 0.0])
            channels.append([])
            pending = len(names) - 1
        elif key == "End":
            in_end_site = 1
            pending = None
        elif key == "{":
            if in_end_site:
                stack.append(-2)  # marker for an End Site block (its OFFSET is ignored)
                in_end_site = 0
            elif pending is None:
                err("unexpected '{'", i)
            else:
                stack.append(pending)
                pending = None
        elif key == "}":
            if not stack:
                err("unbalanced '}'", i)
            stack.pop()
        elif key == "OFFSET":
            if len(tok) != 4:
                err("OFFSET needs 3 numbers", i)
            try:
                vals = [float(t) for t in tok[1:]]
            except ValueError:
                err("bad number in OFFSET", i)
            if stack and stack[-1] >= 0:
                offsets[stack[-1]] = vals
            elif not stack:
                err("OFFSET outside a joint", i)
        elif key == "CHANNELS":
            if not stack or stack[-1] < 0:
                err("CHANNELS outside a joint", i)
            try:
                k = int(tok[1])
            except (IndexError, ValueError):
                err("bad CHANNELS count", i)
            if len(tok) != 2 + k:
                err(f"CHANNELS declares {k} channels but lists {len(tok) - 2}", i)
            channels[stack[-1]] = tok[2:]
        elif key == "MOTION":
            if stack:
                err("MOTION before the hierarchy is closed", i)
            i += 1
            break
        else:
            err("unexpected token", i)
        i += 1
    else:
        raise BVHError(f"{path}: no MOTION section")

    if not names:
        raise BVHError(f"{path}: no joints")

    # Frames: / Frame Time:
    def header(prefix: str, ln: int) -> str:
        while ln < n and not lines[ln].strip():
            ln += 1
        if ln >= n or not lines[ln].strip().startswith(prefix):
            err(f"expected '{prefix}'", min(ln, n - 1))
        return lines[ln].split(":", 1)[1].strip(), ln

    val, i = header("Frames:", i)
    try:
        n_frames = int(val)
    except ValueError:
        err("bad frame count", i)
    val, i = header("Frame Time:", i + 1)
    try:
        frame_time = float(val)
    except ValueError:
        err("bad frame time", i)
    if frame_time <= 0:
        err("frame time must be positive", i)
    i += 1

    n_ch = sum(len(c) for c in channels)
    data_lines = [ln for ln in range(i, n) if lines[ln].strip()]
    if len(data_lines) < n_frames:
        raise BVHError(f"{path}: header says {n_frames} frames but only {len(data_lines)} motion lines")
    data_lines = data_lines[:n_frames]
    rows = [lines[ln].split() for ln in data_lines]
    for ln, r in zip(data_lines, rows):
        if len(r) != n_ch:
            err(f"expected {n_ch} values, got {len(r)}", ln)
    try:
        motion = np.array(rows, dtype=np.float64).reshape(n_frames, n_ch)
    except ValueError:
        for ln, r in zip(data_lines, rows):
            try:
                [float(t) for t in r]
            except ValueError:
                err("bad number in motion data", ln)
        raise
    if not np.all(np.isfinite(motion)):
        bad = int(np.argwhere(~np.isfinite(motion))[0, 0])
        err("non-finite value in motion data", data_lines[bad])

    starts, s = [], 0
    for c in channels:
        starts.append(s)
        s += len(c)
    return BVH(path=path, names=names, parents=parents, offsets=np.array(offsets, dtype=np.float64),
               channels=channels, frame_time=frame_time, motion=motion, channel_start=starts)
