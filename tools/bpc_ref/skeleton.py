"""The feature skeleton: loads ``data/skeleton.json`` (the single definition shared with C++) and builds it.

``data/skeleton.json`` is generated once from a reference BVH with
``PYTHONPATH=tools python3 -m bpc_ref.skeleton --ref <file.bvh> --out data/skeleton.json``.

Joint frames. The Bandai-Namco rig has bone-aligned joint frames (each bone runs along the local x axis of its
parent joint). The feature skeleton uses *world-aligned* rest frames instead: in the rest pose every global
rotation is the identity and the offsets are world-space bone vectors of a symmetric T-pose (facing +Z, Y up,
the character's left at +X). The conversion from a Bandai local rotation ``R_j`` is

    R'_j = A_parent(j) @ R_j @ A_j^T        (joint 0 = Hips: R'_0 = G_Hips @ A_Hips^T, global)
    o'_j = A_parent(j) @ o_j                 (offsets)

with one constant rotation ``A_j`` per joint (``bvh_bind_rotations`` in skeleton.json). Positions from FK
are unchanged by this conversion; what it buys is that mirroring across the x = 0 plane is exactly
``R -> M R M`` (M = diag(-1, 1, 1)) with the left/right joints swapped, and that a BVH written with these
offsets has a clean T-pose rest.
"""
from __future__ import annotations

import argparse
import itertools
import json
import os
from functools import lru_cache
from typing import Dict, List

import numpy as np

REPO_ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
DEFAULT_PATH = os.path.join(REPO_ROOT, "data", "skeleton.json")

JOINT_NAMES = [
    "Hips", "Spine", "Chest", "Neck", "Head",
    "Shoulder_L", "UpperArm_L", "LowerArm_L", "Hand_L",
    "Shoulder_R", "UpperArm_R", "LowerArm_R", "Hand_R",
    "UpperLeg_L", "LowerLeg_L", "Foot_L", "Toes_L",
    "UpperLeg_R", "LowerLeg_R", "Foot_R", "Toes_R",
]
BVH_DROPPED_ROOT = "joint_Root"
FPS = 20
SOURCE_FPS = 30
CONTACT_JOINTS = ["Foot_L", "Toes_L", "Foot_R", "Toes_R"]
CONTACT_THRESHOLD = 0.002   # squared per-frame displacement (m^2) at 20 fps, as HumanML3D
FACE_JOINTS = ["UpperLeg_R", "UpperLeg_L", "UpperArm_R", "UpperArm_L"]  # r_hip, l_hip, r_shoulder, l_shoulder
VERSION = 1


class Skeleton:
    """Read-only view of skeleton.json."""

    def __init__(self, d: dict, path: str = "<dict>"):
        self.d = d
        self.path = path
        self.names: List[str] = d["joints"]
        self.parents: List[int] = d["parents"]
        self.offsets = np.asarray(d["offsets"], dtype=np.float64)          # [J,3] metres
        self.n_joints = len(self.names)
        self.fps = d["fps"]
        self.feature_dim: int = d["feature_dim"]
        self.groups: Dict[str, slice] = {g["name"]: slice(g["start"], g["end"]) for g in d["feature_groups"]}
        self.group_list = [(g["name"], g["start"], g["end"]) for g in d["feature_groups"]]
        self.contact_joints = [self.names.index(n) for n in d["foot_contact"]["joints"]]
        self.contact_threshold = float(d["foot_contact"]["threshold"])
        self.mirror = list(d["mirror"]["joint_map"])
        self.face_joints = [self.names.index(n) for n in d["face_joints"]]
        self.body_parts: Dict[str, List[int]] = {k: [self.names.index(n) for n in v]
                                                 for k, v in d["body_parts"].items()}
        self.bind = np.asarray(d["bvh_bind_rotations"], dtype=np.float64)   # [J,3,3]
        fm = d.get("feature_mirror")
        self.feature_mirror_perm = np.asarray(fm["perm"], dtype=np.int64) if fm else None
        self.feature_mirror_sign = np.asarray(fm["sign"], dtype=np.float32) if fm else None

    def part(self, name: str) -> List[int]:
        """Joint indices of a body part, alias or group (e.g. 'left_up', 'left_arm', 'arms', 'all')."""
        if name in self.body_parts:
            return self.body_parts[name]
        if name in self.d["body_part_aliases"]:
            return self.body_parts[self.d["body_part_aliases"][name]]
        if name in self.d["body_part_groups"]:
            out = []
            for p in self.d["body_part_groups"][name]:
                out += self.body_parts[p]
            return sorted(out)
        raise KeyError(f"unknown body part {name!r} (known: {sorted(self.body_parts)}, "
                       f"{sorted(self.d['body_part_aliases'])}, {sorted(self.d['body_part_groups'])})")


@lru_cache(maxsize=4)
def _load(path: str) -> Skeleton:
    if not os.path.exists(path):
        raise FileNotFoundError(f"skeleton definition not found: {path} (generate it with "
                                f"`python -m bpc_ref.skeleton --ref <bvh> --out {path}`)")
    with open(path) as f:
        d = json.load(f)
    for k in ("version", "joints", "parents", "offsets", "feature_groups", "feature_dim"):
        if k not in d:
            raise ValueError(f"{path}: missing key {k!r}")
    return Skeleton(d, path)


def load_skeleton(path: str = DEFAULT_PATH) -> Skeleton:
    return _load(os.path.abspath(path))


# ----------------------------------------------------------------------------------------------------------
# Generation of skeleton.json from a reference BVH.

def _mirror_name(n: str) -> str:
    return n[:-2] + "_R" if n.endswith("_L") else n[:-2] + "_L" if n.endswith("_R") else n


def _nearest_signed_permutation(G: np.ndarray) -> np.ndarray:
    best, best_score = None, -1e9
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product([1, -1], repeat=3):
            P = np.zeros((3, 3))
            for r, c in enumerate(perm):
                P[r, c] = signs[r]
            if np.linalg.det(P) < 0:
                continue
            s = float(np.sum(P * G))
            if s > best_score:
                best, best_score = P, s
    return best


def feature_groups(n_joints: int):
    J = n_joints
    sizes = [("root_rot_vel", 1), ("root_lin_vel_xz", 2), ("root_height", 1), ("ric", 3 * (J - 1)),
             ("rot6d", 6 * (J - 1)), ("local_vel", 3 * J), ("foot_contact", 4), ("root_rot6d", 6)]
    out, s = [], 0
    for name, n in sizes:
        out.append({"name": name, "start": s, "end": s + n})
        s += n
    return out, s


def feature_mirror(names: List[str], groups) -> (List[int], List[float]):
    """Permutation + sign so that mirror(features)[i] = sign[i] * features[perm[i]]."""
    J = len(names)
    mj = [names.index(_mirror_name(n)) for n in names]
    g = {x["name"]: x["start"] for x in groups}
    D = groups[-1]["end"]
    perm = list(range(D))
    sign = [1.0] * D
    # root yaw velocity flips, root velocity x flips
    sign[g["root_rot_vel"]] = -1.0
    sign[g["root_lin_vel_xz"]] = -1.0
    # positions / velocities: swap joints, negate x
    for grp, first in (("ric", 1), ("local_vel", 0)):
        for j in range(first, J):
            for a in range(3):
                dst = g[grp] + 3 * (j - first) + a
                perm[dst] = g[grp] + 3 * (mj[j] - first) + a
                sign[dst] = -1.0 if a == 0 else 1.0
    # 6D = [r00, r10, r20, r01, r11, r21]; (M R M)[r, c] = m_r m_c R[r, c] with m = (-1, 1, 1)
    m = [-1.0, 1.0, 1.0]
    six = [(0, 0), (1, 0), (2, 0), (0, 1), (1, 1), (2, 1)]
    for grp, joints in (("rot6d", range(1, J)), ("root_rot6d", [0])):
        for k, j in enumerate(joints):
            for e, (r, c) in enumerate(six):
                dst = g[grp] + 6 * k + e
                src_k = (mj[j] - 1) if grp == "rot6d" else 0
                perm[dst] = g[grp] + 6 * src_k + e
                sign[dst] = m[r] * m[c]
    # contacts: Foot_L, Toes_L, Foot_R, Toes_R -> swap pairs
    c0 = g["foot_contact"]
    for i, src in enumerate([2, 3, 0, 1]):
        perm[c0 + i] = c0 + src
    return perm, sign


def build_skeleton_json(ref_bvh: str, ref_frame: int = 0) -> dict:
    from .bvh import read_bvh, forward_kinematics

    b = read_bvh(ref_bvh)
    if b.names[0] != BVH_DROPPED_ROOT or b.names[1:] != JOINT_NAMES:
        raise ValueError(f"{ref_bvh}: unexpected joints {b.names}")
    trans, rots = b.local_transforms()
    pos, glob = forward_kinematics(b.parents, trans, rots)
    G = glob[ref_frame, 1:]                       # [21,3,3] Bandai global frames
    P = pos[ref_frame, 1:]
    # remove the heading of the reference frame (across vector -> facing)
    idx = {n: i for i, n in enumerate(JOINT_NAMES)}
    across = (P[idx["UpperLeg_R"]] - P[idx["UpperLeg_L"]]) + (P[idx["UpperArm_R"]] - P[idx["UpperArm_L"]])
    fwd = np.cross([0.0, 1.0, 0.0], across)
    yaw = np.arctan2(fwd[0], fwd[2])
    c, s = np.cos(-yaw), np.sin(-yaw)
    Ry = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    A = np.stack([_nearest_signed_permutation(Ry @ g) for g in G])
    # T-pose: upper arm, lower arm and hand hang down in the reference frame; turn them horizontal
    for side, ang in (("L", np.pi / 2), ("R", -np.pi / 2)):
        cz, sz = np.cos(ang), np.sin(ang)
        Rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
        for n in ("UpperArm_", "LowerArm_", "Hand_"):
            A[idx[n + side]] = np.round(Rz @ A[idx[n + side]])
    parents21 = [p - 1 for p in b.parents[1:]]
    parents21[0] = -1
    offs = np.zeros((21, 3))
    for j in range(1, 21):
        offs[j] = A[parents21[j]] @ b.offsets[j + 1] / 100.0
    # hips rest offset: the reference hips height above the lowest foot joint in the reference frame
    feet = [idx[n] for n in CONTACT_JOINTS]
    offs[0] = [0.0, (P[0, 1] - P[feet, 1].min()) / 100.0, 0.0]
    # symmetrise (the rig is symmetric to 1e-5 m; this makes mirroring exact for FK)
    mj = [JOINT_NAMES.index(_mirror_name(n)) for n in JOINT_NAMES]
    Mv = np.array([-1.0, 1.0, 1.0])
    offs_sym = 0.5 * (offs + offs[mj] * Mv)
    asym = float(np.abs(offs_sym - offs).max())
    offs = np.round(offs_sym, 6)

    groups, D = feature_groups(21)
    perm, sign = feature_mirror(JOINT_NAMES, groups)
    parts = {
        "left_up": ["Shoulder_L", "UpperArm_L", "LowerArm_L", "Hand_L"],
        "right_up": ["Shoulder_R", "UpperArm_R", "LowerArm_R", "Hand_R"],
        "left_low": ["UpperLeg_L", "LowerLeg_L", "Foot_L", "Toes_L"],
        "right_low": ["UpperLeg_R", "LowerLeg_R", "Foot_R", "Toes_R"],
        "trunk": ["Hips", "Spine", "Chest", "Neck", "Head"],
    }
    return {
        "version": VERSION,
        "description": "bpc feature skeleton (21 joints, Hips = joint 0). Offsets in metres in world-aligned "
                       "rest frames (T-pose, facing +Z, Y up, left = +X). See docs/data.md.",
        "reference_bvh": os.path.basename(ref_bvh),
        "reference_frame": ref_frame,
        "offsets_max_asymmetry_m": asym,
        "units": "metres",
        "up_axis": "Y",
        "forward_axis": "Z",
        "left_axis": "X",
        "fps": FPS,
        "source_fps": SOURCE_FPS,
        "max_frames": 196,
        "min_frames": 24,
        "joints": JOINT_NAMES,
        "parents": parents21,
        "offsets": offs.tolist(),
        "bvh_channels": {"root": ["Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation"],
                         "joint": ["Zrotation", "Xrotation", "Yrotation"],
                         "rotation_convention": "R = Rz @ Rx @ Ry (column vectors), degrees"},
        "bvh_source_root": BVH_DROPPED_ROOT,
        "bvh_bind_rotations": A.astype(int).tolist(),
        "bvh_bind_note": "Bandai local rotation R_j -> feature local rotation A[parent] @ R_j @ A[j]^T "
                         "(Hips: G_Hips @ A[0]^T); Bandai offset o_j -> A[parent] @ o_j / 100",
        "body_parts": parts,
        "body_part_order": ["left_up", "right_up", "left_low", "right_low", "trunk"],
        "body_part_aliases": {"left_arm": "left_up", "right_arm": "right_up", "left_leg": "left_low",
                              "right_leg": "right_low"},
        "body_part_groups": {"arms": ["left_up", "right_up"], "legs": ["left_low", "right_low"],
                             "all": ["left_up", "right_up", "left_low", "right_low", "trunk"]},
        "face_joints": FACE_JOINTS,
        "foot_contact": {"joints": CONTACT_JOINTS, "threshold": CONTACT_THRESHOLD,
                         "rule": "contact[t] = |p[t+1] - p[t]|^2 < threshold (metres, 20 fps)"},
        "feature_dim": D,
        "feature_groups": groups,
        "rot6d_layout": "first two columns of the 3x3 matrix: [r00, r10, r20, r01, r11, r21]",
        "mirror": {"plane": "x = 0", "joint_map": mj,
                   "rotation": "R -> M R M with M = diag(-1, 1, 1), left/right joints swapped",
                   "labels": {"wave-left-hand": "wave-right-hand", "wave-right-hand": "wave-left-hand",
                              "raise-up-left-hand": "raise-up-right-hand",
                              "raise-up-right-hand": "raise-up-left-hand",
                              "walk-turn-left": "walk-turn-right", "walk-turn-right": "walk-turn-left",
                              "walk-left": "walk-right", "walk-right": "walk-left"}},
        "feature_mirror": {"rule": "mirrored[i] = sign[i] * features[perm[i]]", "perm": perm, "sign": sign},
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description="write data/skeleton.json from a reference BVH")
    ap.add_argument("--ref", required=True)
    ap.add_argument("--frame", type=int, default=0)
    ap.add_argument("--out", default=DEFAULT_PATH)
    a = ap.parse_args(argv)
    d = build_skeleton_json(a.ref, a.frame)
    os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
    # compact lists of numbers on one line each for readability
    text = json.dumps(d, indent=1)
    with open(a.out, "w") as f:
        f.write(text + "\n")
    print(f"wrote {a.out} (feature_dim {d['feature_dim']}, offsets asymmetry {d['offsets_max_asymmetry_m']:.2e} m)")


if __name__ == "__main__":
    main()
