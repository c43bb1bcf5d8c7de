"""Reference of the foot-skating clean-up (C++ include/bpc/skeleton/foot_lock.hpp, skel::foot_lock), float64.

What the pipeline does to a generated motion before a user sees it (src/pipeline.cpp, skeleton_motion):

    m = features_to_motion(features)                     # positions of recover_from_ric, rotations, offsets
    foot_lock(m, skeleton, foot_contacts(features))      # contact channels > 0.5

Here: ``motion_from_features`` + ``foot_contacts`` + ``foot_lock`` (``lock_features`` does all three). The
algorithm works on the skeleton as the rotations pose it from the root position (FK; what BVH and glTF show):

1. The root on the ground plane: a contact foot's horizontal position is pinned where the contact began and the
   whole body translated by the correction that keeps it there; with both feet in contact the one planted
   first holds the body, when it lifts the other takes over where it stood the frame before; a landing foot is
   pinned where the correction puts it; between contacts the correction carries over; the correction is
   smoothed over +-smooth_frames (shorter windows at the edges).
2. The legs (leg_ik): what stage 1 leaves is taken up by analytic two-bone IK of hip and knee (the ankle's
   global rotation kept); when a foot lifts, the shift IK gave it fades out over release_frames (smoothstep); a
   pin further than max_ik_shift is let go and the foot fades back before it may be pinned again.

Optionally (floor) the body is lifted where the lowest contact joint of the posed skeleton is below y = 0.
Every step mirrors the C++ line by line (same branch order, same thresholds), so the two agree to float64
rounding; see the C++ file comment for the reasons behind each rule.

Golden case pipeline_foot_lock (golden_pipeline.py) -> tests/test_skeleton.cpp, FootLock.MatchesPython.
"""
from __future__ import annotations

import math
import operator
from dataclasses import dataclass
from typing import Optional, Tuple

import numpy as np

from .features import features_to_local_rotations, fk, recover_from_ric
from .skeleton import Skeleton, load_skeleton


@dataclass
class FootLockOptions:
    """Settings of foot_lock (C++ skel::FootLockOptions; the defaults are what the pipeline uses)."""
    max_contact_height: float = 0.08  # a flag counts only with the foot's lowest contact joint this near the floor (m)
    smooth_frames: int = 2            # half-width of the moving average applied to the root correction (frames)
    floor: bool = True                # lift the body where the lowest foot joint is below y = 0
    leg_ik: bool = True               # stage 2: the legs' IK puts each contact foot exactly on its pin
    release_frames: int = 4           # frames over which IK's shift of a lifted foot fades out
    max_ik_shift: float = 0.15        # a pin further than this from the foot (m, horizontal) is let go


# ------------------------------------------------------------------------------------------------------ helpers
# the float64 GLM helpers of C++ include/bpc/skeleton/rotation.hpp and glm itself, on numpy 3-vectors / 3x3 arrays
# (row-major here: R[r, c]; glm's m[c][r])

def _length(v) -> float:
    return math.sqrt(float(np.dot(v, v)))


def _normalize(v):
    return v * (1.0 / math.sqrt(float(np.dot(v, v))))


def _clamp(v, lo, hi):
    """std::clamp (lo when v < lo, hi when hi < v)."""
    return lo if v < lo else hi if hi < v else v


def axis_angle(axis, angle) -> np.ndarray:
    """Rotation by `angle` about the unit vector `axis` (rotation.hpp axis_angle, Rodrigues)."""
    c, s = math.cos(angle), math.sin(angle)
    k = 1.0 - c
    x, y, z = float(axis[0]), float(axis[1]), float(axis[2])
    return np.array([[c + x * x * k, x * y * k - z * s, x * z * k + y * s],
                     [y * x * k + z * s, c + y * y * k, y * z * k - x * s],
                     [z * x * k - y * s, z * y * k + x * s, c + z * z * k]])


def rotation_between(frm, to) -> np.ndarray:
    """The smallest rotation turning the direction of `frm` into that of `to` (rotation.hpp rotation_between)."""
    u, v = _normalize(frm), _normalize(to)
    c = np.cross(u, v)
    sin_a, cos_a = _length(c), float(np.dot(u, v))
    if sin_a < 1e-12:
        if cos_a > 0:
            return np.eye(3)
        p = np.array([1.0, 0.0, 0.0]) if abs(u[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        return axis_angle(_normalize(np.cross(u, p)), math.pi)
    return axis_angle(c / sin_a, math.atan2(sin_a, cos_a))


def _check_features(f: np.ndarray, skel: Skeleton, who: str):
    """features.hpp detail::check_features."""
    if f.ndim != 2 or f.shape[1] != skel.feature_dim:
        raise ValueError("%s: features have %s channels, the skeleton has %d"
                         % (who, f.shape[1] if f.ndim == 2 else "?", skel.feature_dim))
    if f.shape[0] < 1:
        raise ValueError("%s: no frames" % who)
    if not np.all(np.isfinite(f)):
        raise ValueError("%s: non-finite feature values" % who)


# -------------------------------------------------------------------------------------- features -> motion

def motion_from_features(features, skel: Optional[Skeleton] = None):
    """Unnormalised features [T, D] -> (positions [T, J, 3], local rotations [T, J, 3, 3], offsets [J, 3]),
    float64: C++ skel::features_to_motion (positions of recover_from_ric, not FK of the rotations; rotations of
    features_to_local_rotations, joint 0 global; offsets = the skeleton's). The features are taken as float64
    of their (float32) values, as the C++ reads its float32 Mat."""
    skel = skel or load_skeleton()
    f = np.asarray(features, dtype=np.float64)
    _check_features(f, skel, "recover_root")
    pos = np.asarray(recover_from_ric(f, skel), dtype=np.float64)
    rots = np.asarray(features_to_local_rotations(f, skel), dtype=np.float64)
    return pos, rots, np.array(skel.offsets, dtype=np.float64)


def foot_contacts(features, skel: Optional[Skeleton] = None) -> np.ndarray:
    """Contact flags [T, n_contact] (bool) of features [T, D]: the foot_contact channels > 0.5, joints as
    skeleton.contact_joints (C++ skel::foot_contacts, which compares the float32 value with 0.5f)."""
    skel = skel or load_skeleton()
    f = np.asarray(features)
    _check_features(f.astype(np.float64), skel, "foot_contacts")
    return np.asarray(f[:, skel.groups["foot_contact"]], dtype=np.float32) > np.float32(0.5)


def lock_features(features, skel: Optional[Skeleton] = None, options: Optional[FootLockOptions] = None):
    """What the pipeline shows for generated features [T, D] with the foot lock on (src/pipeline.cpp
    skeleton_motion): motion_from_features, then foot_lock with foot_contacts. -> (positions, rotations)."""
    skel = skel or load_skeleton()
    pos, rots, offs = motion_from_features(features, skel)
    return foot_lock(pos, rots, offs, skel, foot_contacts(features, skel), options)


# ------------------------------------------------------------------------------------------------- stage 2

def _two_bone_ik(rot_t, below_hip, hip, knee, ankle, parent_global, forward, target, pos, glob):
    """foot_lock.hpp detail::two_bone_ik at one frame: `rot_t` [J, 3, 3] (the frame's local rotations), `pos`
    [J, 3] and `glob` [J, 3, 3] (the frame's posed positions and global rotations) are updated in place."""
    H, K, A = pos[hip].copy(), pos[knee].copy(), pos[ankle].copy()
    l1, l2 = _length(K - H), _length(A - K)
    reach_lo, reach_hi = abs(l1 - l2) + 1e-6, (l1 + l2) * (1.0 - 1e-6)
    if l1 < 1e-9 or l2 < 1e-9 or not reach_lo < reach_hi:  # a degenerate leg (a bone under ~5e-7 m) is left as is
        return
    d = _clamp(_length(target - H), reach_lo, reach_hi)
    # (i) the knee angle that gives |ankle - hip| = d, turning the shin in the leg's plane
    cur = math.acos(_clamp(float(np.dot(_normalize(H - K), _normalize(A - K))), -1.0, 1.0))
    want = math.acos(_clamp((l1 * l1 + l2 * l2 - d * d) / (2 * l1 * l2), -1.0, 1.0))
    n = np.cross(K - H, A - K)
    bend = np.eye(3)
    if abs(want - cur) > 1e-12:
        straight = _length(n) < 1e-9 * l1 * l2 or cur > math.pi - 0.05
        if straight:
            n = np.cross(glob[hip] @ np.array([0.0, 0.0, 1.0]), glob[hip] @ np.array([0.0, 1.0, 0.0]))
        n = _normalize(n)
        r_pos, r_neg = axis_angle(n, want - cur), axis_angle(n, cur - want)
        a_pos, a_neg = K + r_pos @ (A - K), K + r_neg @ (A - K)
        if straight:  # a straight leg bends as a knee does: the shin goes back, the knee forward
            bend = r_pos if float(np.dot(a_pos - A, forward)) < float(np.dot(a_neg - A, forward)) else r_neg
        else:
            bend = r_pos if abs(_length(a_pos - H) - d) <= abs(_length(a_neg - H) - d) else r_neg
    # (ii) the whole leg turned about the hip so that the ankle points at the target
    bent_ankle = K + bend @ (A - K)
    swing = rotation_between(bent_ankle - H, target - H)
    ankle_global = glob[ankle].copy()
    glob[hip] = swing @ glob[hip]
    glob[knee] = swing @ bend @ glob[knee]
    rot_t[hip] = parent_global.T @ glob[hip]
    rot_t[knee] = glob[hip].T @ glob[knee]
    rot_t[ankle] = glob[knee].T @ ankle_global
    new_knee, new_ankle = H + swing @ (K - H), H + swing @ (bent_ankle - H)
    for j in below_hip:
        if j == knee:
            pos[j] = new_knee
        elif j == ankle:
            pos[j] = new_ankle
        else:
            pos[j] = pos[j] + (new_ankle - A)


def _legs(skel: Skeleton):
    """Per side (left, right): (hip, knee, ankle, joints below the hip), checked as the C++ does."""
    par, names, J = skel.parents, skel.names, len(skel.parents)

    def descends_from(j, a):
        p = par[j]
        while p >= 0:
            if p == a:
                return True
            p = par[p]
        return False

    legs = []
    for side in range(2):
        ankle = skel.contact_joints[2 * side]
        knee = par[ankle]
        hip = par[knee] if knee >= 0 else -1
        if not hip > 0:
            raise ValueError("foot_lock: joint '%s' has no hip and knee above it for the legs' IK" % names[ankle])
        below = []
        for j in range(J):
            if not descends_from(j, hip):
                continue
            if not (j == knee or j == ankle or descends_from(j, ankle)):
                raise ValueError("foot_lock: joint '%s' hangs from the leg above the ankle '%s'; the legs' IK needs a "
                                 "hip-knee-ankle chain" % (names[j], names[ankle]))
            below.append(j)
        legs.append((hip, knee, ankle, below))
    return legs


def _pin_with_leg_ik(pos, rots, skel, legs, placed, opt, contact_joint, contact_where, root_shift):
    """foot_lock.hpp detail::pin_with_leg_ik: per side the pin of each contact and the shift IK must give the
    foot (fading out after a release, let go beyond max_ik_shift), then two-bone IK per frame on `placed`
    [T, J, 3] (stage 1's posed skeleton) and the same change of the legs' joints in `pos`. In place."""
    T, J = pos.shape[:2]
    shift = np.zeros((T, 2, 2))
    for side in range(2):
        pinned, since_release, cooldown = -1, 0, 0
        target, carried, released = np.zeros(2), np.zeros(2), np.zeros(2)
        for t in range(T):
            k = contact_joint[t, side]
            where = contact_where[t, side] + root_shift[t]  # where stage 1 put it
            if k >= 0 and k != pinned and cooldown == 0:  # a new pin (or the toe takes over)
                target = where + carried
                pinned = k
            let_go = False
            if pinned >= 0 and k == pinned:
                r = target - where
                if _length(r) <= opt.max_ik_shift:
                    carried = r
                    shift[t, side] = r
                    continue
                let_go = True
            if pinned >= 0:  # lifted, or let go: fade out what IK moved it by
                pinned = -1
                released = carried
                since_release = 0
                if let_go:  # slides back to where the motion puts it before it may be pinned again
                    cooldown = opt.release_frames + 1
            since_release += 1
            if cooldown > 0:
                cooldown -= 1
            u = min(1.0, float(since_release) / max(1, opt.release_frames + 1))
            carried = released * (1.0 - u * u * (3.0 - 2.0 * u))
            shift[t, side] = carried
    par = skel.parents
    for t in range(T):
        if not any(_length(shift[t, side]) > 1e-9 for side in range(2)):
            continue
        p = placed[t].copy()
        glob = np.empty((J, 3, 3))
        for j in range(J):
            glob[j] = rots[t, j] if par[j] < 0 else glob[par[j]] @ rots[t, j]
        forward = glob[0] @ np.array([0.0, 0.0, 1.0])  # the rest pose faces +Z
        for side in range(2):
            r = shift[t, side]
            if _length(r) <= 1e-9:
                continue
            hip, knee, ankle, below = legs[side]
            before = p.copy()
            _two_bone_ik(rots[t], below, hip, knee, ankle, glob[par[hip]].copy(), forward,
                         p[ankle] + np.array([r[0], 0.0, r[1]]), p, glob)
            for j in below:
                pos[t, j] += p[j] - before[j]
        placed[t] = p


# ------------------------------------------------------------------------------------------------ foot_lock

def foot_lock(positions, rotations, offsets, skel: Optional[Skeleton], contacts,
              options: Optional[FootLockOptions] = None) -> Tuple[np.ndarray, np.ndarray]:
    """C++ skel::foot_lock(Motion& m, skeleton, contacts, options) on numpy arrays, float64.

    positions [T, J, 3]: the Motion's global positions (as features_to_motion gives them: joint 0 = the root,
    whose position, with `rotations` [T, J, 3, 3] (local, joint 0 global) and `offsets` [J, 3], poses the feet
    by FK); skel None: data/skeleton.json; contacts [T, 4] bool (or T * 4 flat) as foot_contacts for the
    skeleton's contact joints (Foot_L, Toes_L, Foot_R, Toes_R: left foot, then right). Returns new (positions,
    rotations); the inputs are not changed. Stage 1 moves every joint of a frame by the same horizontal offset;
    stage 2 changes the local rotations of the legs' hip, knee and ankle and moves those joints (and the toes)
    by what IK moved them in the posed skeleton; the floor lift moves every joint up. Raises ValueError (the
    C++ throws bpc::Error, same wording) when the sizes do not match, an option is out of range (negative frame
    counts, a non-finite length, a negative max_ik_shift) or, with leg_ik, a contact joint does not hang from a
    hip-knee-ankle chain. T < 2: returned unchanged (as copies)."""
    skel = skel or load_skeleton()
    opt = options or FootLockOptions()
    pos = np.array(positions, dtype=np.float64)
    if pos.ndim != 3 or pos.shape[2] != 3:
        raise ValueError("foot_lock: positions must be [T, J, 3], got shape %s" % (pos.shape,))
    T, J = pos.shape[:2]
    if J != len(skel.names):
        raise ValueError("foot_lock: motion has %d joints, the skeleton %d" % (J, len(skel.names)))
    nc = len(skel.contact_joints)
    if nc != 4:
        raise ValueError("foot_lock: the skeleton has %d contact joints, expected 4 (Foot/Toes, left then right)" % nc)
    c = np.asarray(contacts, dtype=bool)
    if c.size != T * nc:
        raise ValueError("foot_lock: %d contact flags for %d frames x %d joints" % (c.size, T, nc))
    c = c.reshape(T, nc)
    smooth_frames, release_frames = operator.index(opt.smooth_frames), operator.index(opt.release_frames)
    if not (math.isfinite(opt.max_contact_height) and smooth_frames >= 0 and release_frames >= 0
            and math.isfinite(opt.max_ik_shift) and opt.max_ik_shift >= 0):
        raise ValueError("foot_lock: bad options (max_contact_height %g, smooth_frames %d, release_frames %d, "
                         "max_ik_shift %g): the frame counts must be >= 0, the lengths finite and max_ik_shift >= 0"
                         % (opt.max_contact_height, smooth_frames, release_frames, opt.max_ik_shift))
    legs = _legs(skel) if opt.leg_ik else None  # before anything changes (as the C++)
    rots = np.array(rotations, dtype=np.float64)
    if T < 2:
        return pos, rots
    offs = np.asarray(offsets, dtype=np.float64)
    if rots.shape != (T, J, 3, 3) or offs.shape != (J, 3):
        raise ValueError("foot_lock: motion has %d rotations and %d offsets for %d x %d"
                         % (rots.size // 9, offs.size // 3, T, J))
    # the feet pinned are those of the skeleton posed by the rotations from the root position (FK)
    posed = fk(skel, pos[:, 0], rots, offs)

    def side_contact(t, side):
        """(contact index 0..3 or -1, its horizontal position): a flagged contact joint with the foot's lowest
        contact joint below max_contact_height; the first flagged joint (Foot before Toes)."""
        low = min(posed[t, skel.contact_joints[2 * side], 1], posed[t, skel.contact_joints[2 * side + 1], 1])
        if low >= opt.max_contact_height:
            return -1, np.zeros(2)
        for k in range(2 * side, 2 * side + 2):
            if c[t, k]:
                p = posed[t, skel.contact_joints[k]]
                return k, np.array([p[0], p[2]])
        return -1, np.zeros(2)

    corr = np.zeros((T, 2))
    contact_joint = np.full((T, 2), -1, dtype=np.int64)  # per frame and side, for stage 2 too
    contact_where = np.zeros((T, 2, 2))
    anchor = np.zeros((2, 2))
    anchor_joint, landed = [-1, -1], [0, 0]
    holder = -1  # the foot whose pin sets the correction
    last_where = np.zeros((2, 2))
    for t in range(T):
        prev = corr[t - 1].copy() if t > 0 else np.zeros(2)
        where = np.zeros((2, 2))
        joint = [-1, -1]
        for side in range(2):
            joint[side], where[side] = side_contact(t, side)
            contact_joint[t, side] = joint[side]
            contact_where[t, side] = where[side]
            if joint[side] != anchor_joint[side]:
                anchor_joint[side] = -1  # lifted, or the toe takes over
        # the foot planted first holds the body; when it lifts, the other takes over where it stood last frame
        h = -1
        if anchor_joint[0] >= 0 and anchor_joint[1] >= 0:
            h = 0 if landed[0] <= landed[1] else 1
        elif anchor_joint[0] >= 0 or anchor_joint[1] >= 0:
            h = 0 if anchor_joint[0] >= 0 else 1
        if h >= 0 and holder >= 0 and h != holder:
            anchor[h] = last_where[h] + prev
        holder = h
        base = anchor[h] - where[h] if h >= 0 else prev
        for side in range(2):  # a foot that lands is pinned where the correction puts it
            if joint[side] >= 0 and anchor_joint[side] < 0:
                anchor[side] = where[side] + base
                anchor_joint[side] = joint[side]
                landed[side] = t
        corr[t] = base
        last_where = where.copy()
    # smooth the correction (edges: shorter windows)
    smooth = np.zeros((T, 2))
    for t in range(T):
        a, b = max(0, t - smooth_frames), min(T - 1, t + smooth_frames)
        acc = np.zeros(2)
        for u in range(a, b + 1):
            acc = acc + corr[u]
        smooth[t] = acc / float(b - a + 1)
    # stage 1 applied: every joint of a frame moved by the frame's correction (the motion and the posed skeleton)
    d = np.stack([smooth[:, 0], np.zeros(T), smooth[:, 1]], -1)[:, None, :]
    pos += d
    placed = posed + d
    if opt.leg_ik:
        opt2 = FootLockOptions(opt.max_contact_height, smooth_frames, opt.floor, opt.leg_ik, release_frames,
                               opt.max_ik_shift)
        _pin_with_leg_ik(pos, rots, skel, legs, placed, opt2, contact_joint, contact_where, smooth)
    if opt.floor:
        lowest = placed[:, skel.contact_joints, 1].min(1)
        pos[:, :, 1] += np.maximum(0.0, -lowest)[:, None]
    return pos, rots
