"""train.flow_as_vp_teacher: a rectified-flow backbone read on the DDPM path. For a flow that predicts the true
velocity the conversion returns the true epsilon and x0 at every DDPM step; it feeds the flow the scaled latent at
flow time s = b / (a + b)."""
import os
import sys
import unittest

import torch

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "tools"))

from bpc_ref.schedule import DDPMSchedule  # noqa: E402
from bpc_ref.train import flow_as_vp_teacher  # noqa: E402


class FlowAsVpTeacherTests(unittest.TestCase):
    def test_exact_for_the_true_velocity(self):
        g = torch.Generator().manual_seed(0)
        x0 = torch.randn(4, 7, 3, generator=g, dtype=torch.float64)
        eps = torch.randn(4, 7, 3, generator=g, dtype=torch.float64)
        abar = DDPMSchedule().alphas_cumprod.double()
        t = torch.tensor([0, 99, 599, 999])
        zt = abar[t].sqrt()[:, None, None] * x0 + (1 - abar[t]).sqrt()[:, None, None] * eps
        seen = {}

        def true_flow(xs, time, emb, tmask=None):
            s = time / 1000
            seen["s"], seen["xs"] = s, xs
            # the flow path at s must be (1 - s) x0 + s eps: the velocity there is eps - x0
            self.assertLess(float((xs - ((1 - s)[:, None, None] * x0 + s[:, None, None] * eps)).abs().max()), 1e-12)
            return eps - x0

        e, x = flow_as_vp_teacher(true_flow, zt, t, None, abar)
        self.assertLess(float((e - eps).abs().max()), 1e-12)
        self.assertLess(float((x - x0).abs().max()), 1e-12)
        self.assertTrue(bool(((seen["s"] > 0) & (seen["s"] < 1)).all()))
        self.assertGreater(float(seen["s"][-1]), float(seen["s"][0]))  # more noise, later flow time


if __name__ == "__main__":
    unittest.main()
