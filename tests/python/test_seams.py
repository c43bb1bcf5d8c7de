"""tools/bpc_ref/seams.py on synthetic motions: a cross-fade of two versions that disagree shrinks the feet's
movement in the blend (blend_amplitude), a jump at a seam puts the seam far above the motion's own variation."""
import os
import sys
import unittest

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "tools"))
from bpc_ref.seams import measure, plan_seams  # noqa: E402

NAMES = ["Hips", "Foot_L", "Toes_L", "Foot_R", "Toes_R"]


def walk(T, phase):
    """[T, 5, 3]: hips moving forward, feet swinging about them at 1 Hz (20 fps), shifted by `phase` cycles."""
    t = np.arange(T) / 20.0
    pos = np.zeros((T, len(NAMES), 3))
    pos[:, :, 2] = 1.2 * t[:, None]
    pos[:, 0, 1] = 0.9
    for j, side in ((1, 0.0), (2, 0.0), (3, 0.5), (4, 0.5)):
        pos[:, j, 2] += 0.3 * np.sin(2 * np.pi * (t + phase + side))
        pos[:, j, 1] = 0.1 + 0.05 * np.cos(2 * np.pi * (t + phase + side))
    return pos


def cross_fade(a, b, start, n):
    """a until `start`, smoothstep to b over n frames, b after (what the windowed generation does)."""
    x = (np.arange(len(a)) - start + 0.5) / n
    w = np.clip(x, 0.0, 1.0)
    w = (w * w * (3 - 2 * w))[:, None, None]
    return (1 - w) * a + w * b


class SeamMeasures(unittest.TestCase):
    T, W, O = 600, 196, 32

    def seams(self):
        return plan_seams(self.T, self.W, self.O)

    def test_plan(self):
        self.assertEqual(self.seams(), [(164, 32), (328, 32), (492, 32)])

    def test_agreeing_windows_are_not_damped(self):
        r = measure(walk(self.T, 0.0), NAMES, self.seams())
        self.assertAlmostEqual(r["blend_amplitude"]["ratio"], 1.0, delta=0.05)
        self.assertLess(r["seams"]["ratio_mean_to_own_median"], 1.1)

    def test_blending_two_step_phases_shrinks_the_feet(self):
        pos = walk(self.T, 0.0)
        for k, (s, n) in enumerate(self.seams()):  # each window half a step cycle off the one before
            pos = cross_fade(pos, walk(self.T, 0.5 * (k + 1)), s, n)
        r = measure(pos, NAMES, self.seams())
        self.assertLess(r["blend_amplitude"]["ratio"], 0.8)

    def test_a_jump_at_a_seam_stands_out(self):
        pos = walk(self.T, 0.0)
        s0 = self.seams()[0][0] + 10
        pos[s0:, 1:, 2] += 0.1  # the feet jump 10 cm forward inside the first blend
        r = measure(pos, NAMES, self.seams())
        self.assertEqual(r["per_seam"][0]["percentile_of_own"], 100.0)
        self.assertGreater(r["per_seam"][0]["max_d"], 2 * r["own"]["median_max_d"])
        self.assertLess(r["per_seam"][1]["max_d"], 1.1 * r["own"]["median_max_d"])  # the other seams are clean


if __name__ == "__main__":
    unittest.main()
