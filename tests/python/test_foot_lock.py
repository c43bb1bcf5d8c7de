"""bpc_ref.foot_lock, the Python reference of C++ skel::foot_lock (include/bpc/skeleton/foot_lock.hpp): the cases
of tests/test_skeleton.cpp's FootLock tests that need no golden file (the golden comparison with C++ is
FootLock.MatchesPython, golden case pipeline_foot_lock).

    cd tests/python && PYTHONPATH=../../tools /usr/bin/python3 -m unittest test_foot_lock
"""
import copy
import unittest

import numpy as np

from bpc_ref import foot_lock as fl
from bpc_ref.features import fk, recover_from_ric
from bpc_ref.skeleton import Skeleton, load_skeleton


def _rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def gliding_motion(skel, T):
    """As the C++ test's gliding_motion: a T-pose whose whole body glides +2 cm per frame in x, the feet 1 cm above
    the floor; the left foot flagged on frames [0, 15), the right one on [10, 30)."""
    rots = np.repeat(np.eye(3)[None, None], T, 0).repeat(skel.n_joints, 1)
    root = np.stack([0.02 * np.arange(T), np.full(T, 0.9), np.zeros(T)], -1)
    pos = fk(skel, root, rots)
    pos[..., 1] -= pos[0, skel.contact_joints, 1].min() - 0.01
    contacts = np.zeros((T, 4), dtype=bool)
    contacts[:15, :2] = True
    contacts[10:, 2:] = True
    return pos, rots, skel.offsets.copy(), contacts


def jerky_bent_motion(skel, T):
    """gliding_motion with knees bent by 0.7 rad and a root that jerks +-1 cm every other frame (the C++ test's
    jerky_bent_motion): stage 1's smoothing cannot follow the jerk, only the legs' IK holds a foot exactly."""
    pos, rots, offs, contacts = gliding_motion(skel, T)
    n = skel.names.index
    for side in ("_L", "_R"):
        rots[:, n("UpperLeg" + side)] = _rx(-0.35)
        rots[:, n("LowerLeg" + side)] = _rx(0.7)
        rots[:, n("Foot" + side)] = _rx(-0.35)
    root = pos[:, 0].copy()
    root[:, 0] += np.where(np.arange(T) % 2 == 1, 0.01, -0.01)
    return fk(skel, root, rots, offs), rots, offs, contacts


def posed(skel, pos, rots, offs):
    return fk(skel, pos[:, 0], rots, offs)


class FootLockTests(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.skel = load_skeleton()

    def test_leg_ik_pins_a_planted_foot(self):
        s = self.skel
        pos, rots, offs, contacts = jerky_bent_motion(s, 30)
        p_in, r_in = pos.copy(), rots.copy()
        p, r = fl.foot_lock(pos, rots, offs, s, contacts)
        np.testing.assert_array_equal(pos, p_in)  # the inputs are not changed
        np.testing.assert_array_equal(rots, r_in)
        foot_l, foot_r = s.contact_joints[0], s.contact_joints[2]
        q = posed(s, p, r, offs)
        # the left foot's contact [0, 15): where it was at frame 0, at its own height
        p0, r0 = fl.foot_lock(pos, rots, offs, s, contacts, fl.FootLockOptions(leg_ik=False))
        q0 = posed(s, p0, r0, offs)
        for t in range(15):
            self.assertLess(abs(q[t, foot_l, 0] - q[0, foot_l, 0]), 1e-9, t)
            self.assertLess(abs(q[t, foot_l, 2] - q[0, foot_l, 2]), 1e-9, t)
            self.assertLess(abs(q[t, foot_l, 1] - q0[t, foot_l, 1]), 1e-9, t)
            self.assertLess(abs(p[t, foot_l, 0] - p[0, foot_l, 0]), 1e-9, t)  # m.positions move with the legs
        for t in range(11, 30):  # the right one, landed at frame 10
            self.assertLess(np.linalg.norm(q[t, foot_r] - q[10, foot_r]), 1e-9, t)
        # the root alone leaves the foot sliding with the jerk
        slide = np.linalg.norm(q0[1:15, foot_l][:, [0, 2]] - q0[0, foot_l][[0, 2]], axis=-1).max()
        self.assertGreater(slide, 0.005)
        # only the legs' hip, knee and ankle rotations change; the root is where stage 1 put it
        legs = [s.names.index(n) for n in ("UpperLeg_L", "LowerLeg_L", "Foot_L", "UpperLeg_R", "LowerLeg_R", "Foot_R")]
        changed = np.where(np.abs(r - rots).max((0, 2, 3)) > 1e-12)[0]
        self.assertTrue(set(changed) <= set(legs))
        self.assertGreater(len(changed), 0)
        np.testing.assert_array_equal(p[:, 0], p0[:, 0])
        # rotations stay orthonormal
        np.testing.assert_allclose(np.swapaxes(r, -1, -2) @ r, np.broadcast_to(np.eye(3), r.shape), atol=1e-9)

    def test_root_stage_moves_every_joint_by_the_same_offset(self):
        s = self.skel
        pos, rots, offs, contacts = gliding_motion(s, 30)
        p, r = fl.foot_lock(pos, rots, offs, s, contacts, fl.FootLockOptions(leg_ik=False))
        foot_l, foot_r = s.contact_joints[0], s.contact_joints[2]
        for t in range(3, 12):  # away from the smoothing window's edges
            self.assertLess(abs(p[t, foot_l, 0] - pos[0, foot_l, 0]), 1e-9, t)
        for t in range(12, 28):
            self.assertLess(abs(p[t, foot_r, 0] - p[10, foot_r, 0]), 1e-9, t)
        d = p - pos
        self.assertLess(np.abs(d[..., 1]).max(), 1e-12)
        self.assertLess(np.abs(d - d[:, :1]).max(), 1e-12)
        np.testing.assert_array_equal(r, rots)
        # no contacts, or flagged feet high above the floor: nothing moves
        p, r = fl.foot_lock(pos, rots, offs, s, np.zeros_like(contacts))
        np.testing.assert_array_equal(p, pos)
        np.testing.assert_array_equal(r, rots)
        high = pos + np.array([0.0, 0.5, 0.0])
        p, r = fl.foot_lock(high, rots, offs, s, contacts)
        np.testing.assert_array_equal(p, high)

    def test_lifts_feet_out_of_the_floor(self):
        s = self.skel
        pos, rots, offs, contacts = gliding_motion(s, 10)
        pos[..., 1] -= 0.05
        p, _ = fl.foot_lock(pos, rots, offs, s, np.zeros_like(contacts))
        np.testing.assert_allclose(p[:, s.contact_joints, 1].min(1), 0.0, atol=1e-12)
        p, _ = fl.foot_lock(pos, rots, offs, s, np.zeros_like(contacts), fl.FootLockOptions(floor=False))
        np.testing.assert_array_equal(p, pos)

    def test_bad_options_and_sizes_raise(self):
        s = self.skel
        pos, rots, offs, contacts = gliding_motion(s, 12)
        for bad in (dict(release_frames=-1), dict(smooth_frames=-2), dict(max_ik_shift=float("nan")),
                    dict(max_ik_shift=-0.1), dict(max_contact_height=float("inf"))):
            with self.assertRaises(ValueError) as e:
                fl.foot_lock(pos, rots, offs, s, contacts, fl.FootLockOptions(**bad))
            self.assertIn("foot_lock: bad options", str(e.exception))
        # options are checked even where nothing is locked (T < 2), as in C++
        with self.assertRaises(ValueError):
            fl.foot_lock(pos[:1], rots[:1], offs, s, contacts[:1], fl.FootLockOptions(release_frames=-1))
        with self.assertRaises(ValueError) as e:
            fl.foot_lock(pos, rots, offs, s, np.ones(7, dtype=bool))
        self.assertIn("foot_lock: 7 contact flags for 12 frames x 4 joints", str(e.exception))
        with self.assertRaises(ValueError) as e:
            fl.foot_lock(pos, rots[:-1], offs, s, contacts)
        self.assertIn("foot_lock: motion has 231 rotations and 21 offsets for 12 x 21", str(e.exception))
        with self.assertRaises(ValueError) as e:
            fl.foot_lock(pos[:, :-1], rots[:, :-1], offs[:-1], s, contacts)
        self.assertIn("foot_lock: motion has 20 joints, the skeleton 21", str(e.exception))
        # leg IK needs a hip-knee-ankle chain above each foot
        d = copy.deepcopy(s.d)
        d["foot_contact"]["joints"] = ["Spine", "Toes_L", "Foot_R", "Toes_R"]
        odd = Skeleton(d, "odd")
        with self.assertRaises(ValueError) as e:
            fl.foot_lock(pos, rots, offs, odd, np.zeros_like(contacts))
        self.assertIn("foot_lock: joint 'Spine' has no hip and knee above it for the legs' IK", str(e.exception))
        d["foot_contact"]["joints"] = ["Neck", "Toes_L", "Foot_R", "Toes_R"]  # Spine - Chest - Neck, arms on Chest
        with self.assertRaises(ValueError) as e:
            fl.foot_lock(pos, rots, offs, Skeleton(d, "odd"), np.zeros_like(contacts))
        self.assertIn("foot_lock: joint 'Shoulder_L' hangs from the leg above the ankle 'Neck'; the legs' IK needs a "
                      "hip-knee-ankle chain", str(e.exception))
        fl.foot_lock(pos, rots, offs, Skeleton(d, "odd"), np.zeros_like(contacts), fl.FootLockOptions(leg_ik=False))
        d["foot_contact"]["joints"] = ["Foot_L", "Foot_R"]
        with self.assertRaises(ValueError) as e:
            fl.foot_lock(pos, rots, offs, Skeleton(d, "two"), contacts[:, :2])
        self.assertIn("the skeleton has 2 contact joints, expected 4", str(e.exception))

    def test_no_op_for_fewer_than_two_frames(self):
        s = self.skel
        pos, rots, offs, contacts = gliding_motion(s, 5)
        pos[..., 1] -= 0.5  # below the floor: a lock of >= 2 frames would lift it
        for T in (0, 1):
            p, r = fl.foot_lock(pos[:T], rots[:T], offs, s, contacts[:T])
            np.testing.assert_array_equal(p, pos[:T])
            np.testing.assert_array_equal(r, rots[:T])
        p, _ = fl.foot_lock(pos[:2], rots[:2], offs, s, contacts[:2])
        self.assertGreater(np.abs(p - pos[:2]).max(), 0.1)

    def test_features_helpers(self):
        s = self.skel
        rng = np.random.RandomState(0)
        F = (0.1 * rng.standard_normal((6, s.feature_dim))).astype(np.float32)
        fc = s.groups["foot_contact"]
        F[:, fc] = rng.uniform(0, 1, size=(6, 4)).astype(np.float32)
        F[0, fc.start] = 0.5  # not above 0.5
        c = fl.foot_contacts(F, s)
        self.assertEqual(c.shape, (6, 4))
        np.testing.assert_array_equal(c, F[:, fc] > 0.5)
        self.assertFalse(c[0, 0])
        pos, rots, offs = fl.motion_from_features(F, s)
        np.testing.assert_array_equal(pos, recover_from_ric(F.astype(np.float64), s))
        np.testing.assert_array_equal(offs, s.offsets)
        p, r = fl.lock_features(F, s)
        p2, r2 = fl.foot_lock(pos, rots, offs, s, c)
        np.testing.assert_array_equal(p, p2)
        np.testing.assert_array_equal(r, r2)
        with self.assertRaises(ValueError) as e:
            fl.foot_contacts(F[:, :-1], s)
        self.assertIn("foot_contacts: features have 256 channels, the skeleton has 257", str(e.exception))


if __name__ == "__main__":
    unittest.main()
