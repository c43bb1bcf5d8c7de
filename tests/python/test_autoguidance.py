"""Autoguidance in the Python reference (pipeline.Model.sample_latent, autoguidance=): the flow backbone guided by
a weaker backbone, v = g + w (v_c - g) (GenerateParams::autoguidance in C++; the golden e2e_autoguidance checks
the two agree). On data/test_model, with the flow backbone itself as the guide, every weight gives the unguided
sampler; with another backbone the weight matters; the errors name what is wrong."""
import os
import sys
import unittest

import torch

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "tools"))

from bpc_ref.pipeline import Model  # noqa: E402

MODEL = os.path.join(os.path.dirname(__file__), "..", "..", "data", "test_model")


class AutoguidanceTests(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        torch.set_num_threads(1)
        cls.m = Model(MODEL, double=True)
        cls.emb = cls.m.embed("a person waves with the right hand")

    def gen(self, **kw):
        return self.m.generate(self.emb, 8, 7, "flow", **kw)

    def test_self_guide_is_the_unguided_sampler(self):
        self.m.flow_guide = self.m.denoisers["flow"]
        try:
            plain = self.gen(guidance=1.0)
            for w in (2.0, 5.0):
                self.assertLess(float((self.gen(autoguidance=w) - plain).abs().max()), 1e-12)
        finally:
            self.m.flow_guide = None

    def test_another_guide_changes_the_motion_with_the_weight(self):
        self.m.flow_guide = self.m.denoisers["ddpm"]
        try:
            plain = self.gen(guidance=1.0)
            self.assertTrue(torch.equal(self.gen(autoguidance=1.0), plain))  # w 1: no guide call
            a2, a3 = self.gen(autoguidance=2.0), self.gen(autoguidance=3.0)
            self.assertGreater(float((a2 - plain).abs().max()), 1e-3)
            self.assertGreater(float((a3 - a2).abs().max()), 1e-3)
        finally:
            self.m.flow_guide = None

    def test_errors(self):
        with self.assertRaisesRegex(ValueError, "no guide backbone"):
            self.gen(autoguidance=2.0)
        self.m.flow_guide = self.m.denoisers["flow"]
        try:
            with self.assertRaisesRegex(ValueError, "replaces classifier-free guidance"):
                self.gen(autoguidance=2.0, guidance=3.0)
        finally:
            self.m.flow_guide = None
        self.assertTrue(torch.equal(self.gen(autoguidance=0.0), self.gen()))  # 0: CFG with the model's scale


if __name__ == "__main__":
    unittest.main()
