"""Golden cases of the non-network pipeline: RNG, noise schedule, samplers, phase manifold and edits,
skeleton features and BVH (float64 references; see docs/pipeline.md).

    PYTHONPATH=tools /usr/bin/python3 -m bpc_ref.golden_pipeline [--out data/golden] [--only NAME ...]

Cases (registered with bpc_ref.golden.case, so `python -m bpc_ref.golden` runs them too when this module
is listed in golden.EXTRA_MODULES):
    pipeline_rng        SplitMix64 words and Box-Muller normals for a few seeds
    pipeline_schedule   alphas_cumprod, DDIM / LCM timesteps, LCM boundary coefficients
    pipeline_sampler    DDIM / LCM (1, 2, 4 steps) / flow on a toy predictor, noise from the RNG
    pipeline_phase      random A, F, S, B; manifold with / without B; every edit kind (raw case: also writes
                        pipeline_phase.json with the edit lists and the parser cases)
    pipeline_skeleton   a SYNTHETIC Bandai-hierarchy BVH (pipeline_synthetic.bvh, 30 fps) -> motion ->
                        features, and features -> positions / rotations (raw case)
    pipeline_part_edit  kinematic part edits (bpc_ref.part_edit) of a SYNTHETIC periodic walk (FK of sinusoidal
                        joint rotations): A, F, S on arms, legs (root following), trunk (pelvis), frame ramps,
                        periodic continuation and held ends, the whole body
    pipeline_foot_lock  the foot lock (bpc_ref.foot_lock, C++ skel::foot_lock) of the SYNTHETIC walk's features
                        made to skate (root velocity scaled and wobbling, a root jump, the root below the floor,
                        contact channels from the feet's heights): features_to_motion -> foot_lock for the
                        default options, without the legs' IK, without smoothing (max_ik_shift 0.15 and 0.4),
                        and a strict set
No real motion data and nothing derived from it is written.
"""
import argparse
import json
import math
import os

import numpy as np
import torch

from bpc_ref import golden
from bpc_ref import phase as ph
from bpc_ref import schedule as sc
from bpc_ref.rng import Rng

case = golden.case
MY_CASES = ["pipeline_rng", "pipeline_schedule", "pipeline_sampler", "pipeline_phase", "pipeline_skeleton",
            "pipeline_part_edit", "pipeline_foot_lock"]


def _i64(u):
    """uint64 -> the int64 with the same bits (npz has no uint64 reader on the C++ side)."""
    return u - (1 << 64) if u >= (1 << 63) else u


# ------------------------------------------------------------------------------------------------ rng
RNG_SEEDS = [0, 1, 7, 12345, (1 << 64) - 1]


@case("pipeline_rng")
def _rng():
    out = {"seeds": np.array([_i64(s) for s in RNG_SEEDS], dtype=np.int64)}
    for i, s in enumerate(RNG_SEEDS):
        r = Rng(s)
        out["u64.%d" % i] = np.array([_i64(r.next_u64()) for _ in range(4)], dtype=np.int64)
        r = Rng(s)
        out["uniform.%d" % i] = np.array([r.uniform() for _ in range(4)], dtype=np.float64)
        r = Rng(s)
        # two calls: an odd count (drops the last sine) then an even one
        out["normal7.%d" % i] = r.normal(7)
        out["normal4.%d" % i] = r.normal(4)
    r = Rng(2024)
    out["normal_big"] = r.normal(4096)
    return out


# ------------------------------------------------------------------------------------------- schedule
@case("pipeline_schedule")
def _schedule():
    s = sc.DDPMSchedule()
    bound = np.array([sc.lcm_boundary(t) for t in (0, 1, 299, 399, 699, 799, 999)], dtype=np.float64)
    return {"alphas_cumprod": s.alphas_cumprod.numpy(),
            "ddim50": np.array(sc.ddim_timesteps(50), dtype=np.int64),
            "ddim10": np.array(sc.ddim_timesteps(10), dtype=np.int64),
            "ddim7": np.array(sc.ddim_timesteps(7), dtype=np.int64),
            "lcm_boundary_t": np.array([0, 1, 299, 399, 699, 799, 999], dtype=np.int64),
            "lcm_boundary": bound}


# ------------------------------------------------------------------------------------------- samplers
SAMPLER_ROWS, SAMPLER_COLS = 4, 6


def toy_predictor(params, tscale):
    """eps = tanh(z W^T + b t tscale), one (W, b) for the conditional and one for the unconditional call."""
    def fn(z, t, cond=True):
        w, b = params["Wc"] if cond else params["Wu"], params["bc"] if cond else params["bu"]
        return torch.tanh(z @ w.T + b * (float(t) * tscale))
    return fn


@case("pipeline_sampler")
def _sampler():
    g = golden.generator("pipeline_sampler")
    d = SAMPLER_COLS
    p = {"Wc": golden.randn(g, d, d, scale=0.5), "bc": golden.randn(g, d, scale=0.5),
         "Wu": golden.randn(g, d, d, scale=0.5), "bu": golden.randn(g, d, scale=0.5)}
    out = {k: golden.f32(v) for k, v in p.items()}
    s = sc.DDPMSchedule()
    n = SAMPLER_ROWS * d

    def noise(rng):
        return torch.from_numpy(rng.normal(n)).double().reshape(SAMPLER_ROWS, d)

    eps = toy_predictor(p, 1.0 / 1000.0)
    for steps, guid in ((10, 7.5), (5, 1.0)):
        rng = Rng(11)
        z = noise(rng)
        out["ddim.%d.z" % steps] = golden.f32(z)
        out["ddim.%d.out" % steps] = golden.f64(sc.ddim_sample(eps, z, s, num_steps=steps, guidance=guid))
    for steps in (1, 2, 4):
        rng = Rng(21)
        z = noise(rng)
        noises = [noise(rng) for _ in sc.LCM_TIMESTEPS[steps][1:]]
        out["lcm.%d.z" % steps] = golden.f32(z)
        out["lcm.%d.out" % steps] = golden.f64(sc.lcm_sample(lambda zz, t: eps(zz, t, True), z, s,
                                                            sc.LCM_TIMESTEPS[steps], noises))
    vel = toy_predictor(p, 1.0)
    for steps, guid in ((8, 5.0), (3, 1.0)):
        rng = Rng(31)
        z = noise(rng)
        out["flow.%d.z" % steps] = golden.f32(z)
        out["flow.%d.out" % steps] = golden.f64(sc.flow_sample(vel, z, num_steps=steps, guidance=guid))
    return out


# ---------------------------------------------------------------------------------------------- phase
PHASE_T, PHASE_K = 30, 2
EDIT_CASES = [
    ("a_right_arm", ["right_arm.A*=1.5"], False),
    ("a_channel_range", ["left_up.A.1*=0.25@5:20:3"], False),
    ("f_legs", ["legs.F*=0.5"], False),
    ("f_range_blend", ["right_leg.F.0*=2@8:22:4"], False),
    ("s_shift", ["right_arm.S+=0.125"], False),
    ("s_range", ["trunk.S.1+=-0.3@0:10:2"], False),
    ("b_offset", ["all.B+=0.2@12:30:5"], True),
    ("combo", ["arms.A*=2", "right_arm.S+=0.25@3:17", "legs.F*=1.5@10:25:3", "left_leg.F.1*=0.5"], False),
    ("combo_offset", ["all.B.0+=-0.5", "legs.F*=0.75", "trunk.A*=0"], True),
]
PARSE_OK = ["right_arm.A*=1.5", "legs.F*=0.5", "right_arm.S+=0.125", "right_arm.A.0*=2@10:60:5",
            "  all.B+=-1e-2  ", "left_up.S.1+=+.5@0:3", "trunk.F*=5.@007:10:0", "arms.A*=1E+1@1:2"]
PARSE_BAD = [("right_hand.A*=2", "unknown body part"), ("right_arm.A+=2", "A and F are scaled"),
             ("right_arm.S*=2", "A and F are scaled"), ("right_arm.X*=2", "cannot parse edit"),
             ("right_arm.A*=", "cannot parse edit"), ("right_arm.A*=2@5", "cannot parse edit"),
             ("Right_arm.A*=2", "cannot parse edit"), ("right_arm.A.*=2", "cannot parse edit"),
             ("right_arm.A*=2@1:2:3:4", "cannot parse edit"), ("right_arm.A*=1.2.3", "bad number"),
             ("right_arm.A*=e5", "bad number"), ("right_arm.A*=1e999", "not finite"),
             ("right_arm.A*=2 @1:5", "cannot parse edit"), ("", "cannot parse edit")]


def phase_params(seed_name):
    g = golden.generator(seed_name)
    shp = (PHASE_T, len(ph.PARTS), PHASE_K)
    return {"A": golden.randn(g, *shp, scale=0.5).abs(),
            "F": (1.0 + golden.randn(g, *shp, scale=0.5).abs()).float().double(),
            "S": (torch.rand(*shp, generator=g, dtype=torch.float32) - 0.5).double(),
            "B": golden.randn(g, *shp, scale=0.3)}


@case("pipeline_phase", raw=True)
def _phase(out_dir):
    prm = phase_params("pipeline_phase")
    out = {"in." + k: golden.f32(v) for k, v in prm.items()}
    out["manifold"] = golden.f64(ph.manifold(prm, with_offset=False))
    out["manifold_b"] = golden.f64(ph.manifold(prm, with_offset=True))
    for name, texts, wo in EDIT_CASES:
        r = ph.apply_edits(prm, [ph.parse_edit(t) for t in texts], with_offset=wo)
        for k in "AFSB":
            out["edit.%s.%s" % (name, k)] = golden.f64(r[k])
        out["edit.%s.manifold" % name] = golden.f64(ph.manifold(r, with_offset=wo))
    for n, (s, e, b) in enumerate([(None, None, 0), (5, 20, 3), (0, 4, 6), (25, 30, 2), (10, 11, 0)]):
        out["weights.%d" % n] = golden.f64(ph.edit_weights(PHASE_T, s, e, b))
    golden.save(out_dir, "pipeline_phase", out)
    parsed = []
    for t in PARSE_OK:
        parsed.append({"text": t, "edit": ph.parse_edit(t)})
    bad = []
    for t, why in PARSE_BAD:
        try:
            ph.parse_edit(t)
            bad.append({"text": t, "expect": why, "python": "accepted"})
        except ValueError as e:
            bad.append({"text": t, "expect": why, "python": str(e)})
    meta = {"T": PHASE_T, "K": PHASE_K, "parts": ph.PARTS,
            "weights": [[None, None, 0], [5, 20, 3], [0, 4, 6], [25, 30, 2], [10, 11, 0]],
            "edit_cases": [{"name": n, "edits": t, "with_offset": wo} for n, t, wo in EDIT_CASES],
            "parse_ok": parsed, "parse_bad": bad}
    with open(os.path.join(out_dir, "pipeline_phase.json"), "w") as f:
        json.dump(meta, f, indent=1)


# ------------------------------------------------------------------------------------------- skeleton
SYNTH_FRAMES = 31            # at 30 fps -> 20 frames at 20 fps
SYNTH_FRAME_TIME = 0.0333333  # as the Bandai files


def _rot(axis, ang):
    c, s = math.cos(ang), math.sin(ang)
    if axis == "X":
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    if axis == "Y":
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def synthetic_bvh_text(skel):
    """A synthetic walk-like motion on the Bandai hierarchy (joint_Root + the 21 joints, bone-aligned frames,
    6 channels per joint, centimetres, ZXY degrees, 30 fps), built from world-aligned local rotations R'
    through R_bandai = A[parent]^T R' A[j] (Hips: R' A[0])."""
    from bpc_ref.bvh import matrix_to_euler_zxy
    A = skel.bind
    par = skel.parents
    J = skel.n_joints
    # Bandai offsets (cm): o = A[parent]^T o' * 100; Hips offset as the source files (under joint_Root)
    offs = np.zeros((J, 3))
    for j in range(1, J):
        offs[j] = A[par[j]].T @ skel.offsets[j] * 100.0
    offs[0] = [0.0, 93.9241, -3.0]
    lines = ["HIERARCHY", "ROOT joint_Root", "{", "  OFFSET 0 0 0",
             "  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"]
    children = {j: [c for c in range(J) if par[c] == j] for j in range(J)}

    def emit(j, depth):
        ind = "  " * depth
        lines.append("%sJOINT %s" % (ind, skel.names[j]))
        lines.append(ind + "{")
        lines.append("%s  OFFSET %s" % (ind, " ".join("%.6g" % v for v in offs[j])))
        lines.append(ind + "  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation")
        for c in children[j]:
            emit(c, depth + 1)
        if not children[j]:
            lines.extend([ind + "  End Site", ind + "  {", ind + "    OFFSET 0 0 0", ind + "  }"])
        lines.append(ind + "}")

    emit(0, 1)
    lines.append("}")
    lines += ["MOTION", "Frames:\t%d" % SYNTH_FRAMES, "Frame Time:\t%g" % SYNTH_FRAME_TIME]
    rng = np.random.RandomState(5)
    phase0 = rng.uniform(0, 2 * np.pi, size=(J, 3))
    amp = rng.uniform(0.05, 0.5, size=(J, 3))
    for t in range(SYNTH_FRAMES):
        tt = t / 30.0
        vals = []
        # joint_Root: a slow drift and yaw (folded into Hips by the reader)
        root_pos = [1.5 * tt, 0.0, -0.8 * tt]
        root_rot = _rot("Y", 0.1 * tt)
        vals += root_pos + list(matrix_to_euler_zxy(root_rot))
        for j in range(J):
            ang = amp[j] * np.sin(2 * np.pi * 1.3 * tt + phase0[j])
            Rp = _rot("Z", ang[0]) @ _rot("X", ang[1]) @ _rot("Y", ang[2])
            if j == 0:
                Rp = _rot("Y", 0.4 + 0.6 * tt) @ Rp   # turning while walking
                R = Rp @ A[0]
                pos = offs[0] + np.array([20.0 * math.sin(0.4 + 0.3 * tt), 2.0 * math.sin(2 * np.pi * 2.6 * tt),
                                          110.0 * tt])
            else:
                R = A[par[j]].T @ Rp @ A[j]
                pos = offs[j] + 1e-4 * rng.standard_normal(3)
            vals += list(pos) + list(matrix_to_euler_zxy(R))
        lines.append(" ".join("%.6f" % v for v in vals))
    return "\n".join(lines) + "\n"


@case("pipeline_skeleton", raw=True)
def _skeleton(out_dir):
    from bpc_ref import features as ft
    from bpc_ref.skeleton import load_skeleton
    skel = load_skeleton()
    os.makedirs(out_dir, exist_ok=True)
    bvh_path = os.path.join(out_dir, "pipeline_synthetic.bvh")
    with open(bvh_path, "w") as f:
        f.write(synthetic_bvh_text(skel))
    pos, rots, offs = ft.load_bvh_motion(bvh_path, skel)
    F = ft.motion_to_features(pos, rots, skel)
    out = {"motion.positions": pos, "motion.rotations": rots, "motion.offsets": offs, "features": F}
    g = golden.generator("pipeline_skeleton")
    noisy = (torch.from_numpy(F).double() + golden.randn(g, *F.shape, scale=0.05)).float().numpy()
    for name, feats in (("clean", F), ("noisy", noisy)):
        f64 = feats.astype(np.float64)
        out["in.%s" % name] = feats
        out["positions.%s" % name] = ft.recover_from_ric(f64, skel)
        out["rotations.%s" % name] = ft.features_to_local_rotations(f64, skel)
    # non-canonical features of the raw motion (canonical=False path)
    out["features_raw"] = ft.motion_to_features(pos, rots, skel, canonical=False)
    golden.save(out_dir, "pipeline_skeleton", out)


# ------------------------------------------------------------------------------------------ part edit
def synthetic_walk_features(skel, T=97, period=24.0):
    """Features [T - 1, D] of a SYNTHETIC periodic walk-like motion: limbs swinging about x with `period`
    frames (arms against legs), knees / elbows bending twice per cycle, a pelvis bob and tilt, the spine
    swaying, the root walking forward at 1.2 m/s while turning slowly. Built by FK, no real data."""
    from bpc_ref import features as ft
    t = np.arange(T)
    ph = 2 * np.pi * t / period

    def rx(a):
        c, s = np.cos(a), np.sin(a)
        o, z = np.ones_like(a), np.zeros_like(a)
        return np.stack([o, z, z, z, c, -s, z, s, c], -1).reshape(a.shape + (3, 3))

    rots = np.repeat(np.eye(3)[None, None], T, 0).repeat(skel.n_joints, 1)
    n = skel.names.index
    swing = {"UpperLeg_L": 0.45, "UpperLeg_R": -0.45, "UpperArm_L": -0.35, "UpperArm_R": 0.35}
    for name, amp in swing.items():
        rots[:, n(name)] = rx(amp * np.sin(ph))
    for name, amp, off in (("LowerLeg_L", 0.4, 0.0), ("LowerLeg_R", 0.4, np.pi), ("LowerArm_L", 0.25, 0.5),
                           ("LowerArm_R", 0.25, np.pi + 0.5), ("Foot_L", 0.2, 1.0), ("Foot_R", 0.2, np.pi + 1.0)):
        rots[:, n(name)] = rx(amp * (1 - np.cos(ph + off)))
    rots[:, n("Spine")] = ft.rot_y(0.08 * np.sin(ph))
    rots[:, n("Chest")] = rx(0.05 * np.sin(2 * ph))
    rots[:, 0] = ft.rot_y(0.004 * t) @ rx(0.06 + 0.03 * np.sin(2 * ph))
    root = np.stack([np.zeros(T), 0.93 + 0.02 * np.cos(2 * ph), np.zeros(T)], -1)
    for k in range(1, T):  # forward along the heading, 0.06 m per frame (20 fps)
        root[k, [0, 2]] = root[k - 1, [0, 2]] + 0.06 * np.array([np.sin(0.004 * k), np.cos(0.004 * k)])
    return ft.motion_to_features(ft.fk(skel, root, rots), rots, skel)


PART_EDIT_CASES = [  # (name, part, kind, value, weight ramp, root_follows, period)
    ("A15_left_up", "left_up", "A", 1.5, False, False, 0.0),
    ("A05_trunk_ramp", "trunk", "A", 0.5, True, False, 0.0),
    ("A13_legs_root", "legs", "A", 1.3, False, True, 0.0),
    ("F05_legs_root", "legs", "F", 0.5, False, True, 24.0),
    ("F15_right_up_hold", "right_up", "F", 1.5, False, False, 0.0),
    ("S6_right_up", "right_up", "S", 6.0, False, False, 24.0),
    ("Sm4_trunk_ramp", "trunk", "S", -4.0, True, False, 24.0),
    ("F075_all", "all", "F", 0.75, False, False, 24.0),
]


@case("pipeline_part_edit")
def _part_edit():
    from bpc_ref.part_edit import PartEdit, apply_part_edit
    from bpc_ref.skeleton import load_skeleton
    skel = load_skeleton()
    F = synthetic_walk_features(skel)
    T = F.shape[0]
    ramp = np.clip((np.arange(T) - 20) / 30.0, 0.0, 1.0)  # 0 before frame 20, 1 from frame 50
    out = {"in.features": F, "in.ramp": ramp}
    for name, part, kind, value, use_ramp, follows, period in PART_EDIT_CASES:
        e = PartEdit(list(skel.part(part)), kind, value, ramp if use_ramp else None, follows, period)
        out["in.joints." + name] = np.array(e.joints, dtype=np.int64)
        # [kind (character code), value, ramp weights (0 / 1), root follows (0 / 1), period]
        out["in.params." + name] = np.array([ord(kind), value, use_ramp, follows, period], dtype=np.float64)
        out["out." + name] = apply_part_edit(F, skel, e).astype(np.float32)  # what C++ returns; keeps the file small
    return out


# ------------------------------------------------------------------------------------------ foot lock
FOOT_LOCK_OPTIONS = [  # (name, max_contact_height, smooth_frames, floor, leg_ik, release_frames, max_ik_shift)
    ("default", 0.08, 2, True, True, 4, 0.15),
    ("no_ik", 0.08, 2, True, False, 4, 0.15),
    ("no_smooth", 0.08, 0, True, True, 4, 0.15),     # the holder exact: IK only for the other foot (let go here)
    ("no_smooth_far", 0.08, 0, True, True, 6, 0.4),  # ... held up to 0.4 m: the legs stretched to their reach
    ("strict", 0.06, 3, False, True, 1, 0.05),
]


def foot_lock_features(skel):
    """Features [60, D] of the SYNTHETIC walk (synthetic_walk_features) made to skate: the root velocity scaled
    and wobbling, the heading wobbling, a 0.5 m jump of the root at row 44 (under the left foot's contact: a pin
    the legs cannot reach), the root 3 cm lower on rows 30-36 (the posed feet below the floor); contact channels
    flag Foot while the ankle is below 4.5 cm and Toes while the toes are below 3 cm (so a contact goes toes ->
    foot -> toes), plus two flags of a foot high in the air (rows 9 and 21: not a contact)."""
    F = synthetic_walk_features(skel, T=61).astype(np.float64)
    g = skel.groups
    T = F.shape[0]
    t = np.arange(T)
    lv, rv, rh = g["root_lin_vel_xz"].start, g["root_rot_vel"].start, g["root_height"].start
    F[:, lv] += 0.01 * np.sin(2 * np.pi * t / 7.0)
    F[:, lv + 1] *= 1.25 + 0.1 * np.sin(2 * np.pi * t / 11.0)
    F[:, rv] += 0.01 * np.sin(2 * np.pi * t / 13.0)
    F[44, lv + 1] += 0.5
    F[30:37, rh] -= 0.03
    y = F[:, g["ric"]].reshape(T, skel.n_joints - 1, 3)[:, :, 1]  # ric y is absolute
    c = np.zeros((T, 4))
    for k, j in enumerate(skel.contact_joints):
        c[:, k] = y[:, j - 1] < (0.045 if k % 2 == 0 else 0.03)
    c[9, 0] = c[21, 3] = 1.0
    F[:, g["foot_contact"]] = c
    return F.astype(np.float32)


@case("pipeline_foot_lock")
def _foot_lock():
    from bpc_ref import foot_lock as fl
    from bpc_ref.skeleton import load_skeleton
    skel = load_skeleton()
    F = foot_lock_features(skel)
    pos, rots, offs = fl.motion_from_features(F, skel)
    contacts = fl.foot_contacts(F, skel)
    out = {"in.features": F}
    rng = np.random.RandomState(3)
    for name, *prm in FOOT_LOCK_OPTIONS:
        opt = fl.FootLockOptions(*prm)
        p, r = fl.foot_lock(pos, rots, offs, skel, contacts, opt)
        # far from every branch (contact height, max_ik_shift, ...): tiny changes of the thresholds or of the input
        # change the output tinily, so float64 rounding in C++ cannot take another branch
        h, k = prm[0], prm[5]
        for o, noise in ((fl.FootLockOptions(h + 1e-7, *prm[1:]), 0.0), (fl.FootLockOptions(h - 1e-7, *prm[1:]), 0.0),
                         (fl.FootLockOptions(*prm[:5], k + 1e-7), 0.0), (fl.FootLockOptions(*prm[:5], k - 1e-7), 0.0),
                         (opt, 1e-9)):
            p2, r2 = fl.foot_lock(pos + noise * rng.standard_normal(pos.shape), rots, offs, skel, contacts, o)
            e = max(np.abs(p2 - p).max(), np.abs(r2 - r).max())
            if e > 1e-6:
                raise RuntimeError("pipeline_foot_lock %s: a branch of foot_lock is within rounding (change %g)"
                                   % (name, e))
        out["in.options." + name] = np.array(prm, dtype=np.float64)
        out["out.positions." + name] = p.astype(np.float32)  # C++ compares with a tolerance; keeps the file small
        out["out.rotations." + name] = r.astype(np.float32)
    return out


def main():
    torch.set_num_threads(1)
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="data/golden")
    ap.add_argument("--only", nargs="*")
    a = ap.parse_args()
    for n in a.only or MY_CASES:
        fn, raw = golden.CASES[n]
        with torch.no_grad():
            if raw:
                fn(a.out)
            else:
                golden.save(a.out, n, fn())
        print("wrote", n)


if __name__ == "__main__":
    main()
