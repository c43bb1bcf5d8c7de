"""train.shift_flow_times (train.flow.t_shift): the flow stage's training times under SD3's time shift."""
import os
import sys
import unittest

import torch

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "tools"))
from bpc_ref.train import shift_flow_times  # noqa: E402


class FlowTimeShift(unittest.TestCase):
    def setUp(self):
        self.u = torch.linspace(0, 1, 101)

    def test_shift_one_is_uniform(self):
        self.assertTrue(torch.equal(shift_flow_times(self.u, 1.0), self.u))

    def test_shift_keeps_the_ends_and_order(self):
        t = shift_flow_times(self.u, 3.0)
        self.assertAlmostEqual(t[0].item(), 0.0, places=7)
        self.assertAlmostEqual(t[-1].item(), 1.0, places=6)
        self.assertTrue(bool((t[1:] > t[:-1]).all()))

    def test_shift_above_one_favours_high_noise(self):
        # median of U(0,1) is 0.5; shifted by 3 it moves to 3 * 0.5 / (1 + 2 * 0.5) = 0.75
        self.assertAlmostEqual(shift_flow_times(torch.tensor([0.5]), 3.0).item(), 0.75, places=6)
        g = torch.Generator().manual_seed(0)
        t = shift_flow_times(torch.rand(20000, generator=g), 3.0)
        self.assertGreater((t > 0.6).float().mean().item(), 0.6)  # uniform: 0.4

    def test_bad_shift_is_refused(self):
        for bad in (0.0, -1.0, float("nan"), float("inf")):
            with self.assertRaises(ValueError):
                shift_flow_times(self.u, bad)


if __name__ == "__main__":
    unittest.main()
