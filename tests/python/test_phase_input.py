"""phase.PhaseExtractor's root-relative input (phase.input "root_relative"): a part's input channel is its joint's
velocity minus the root's, in raw units over the joint's std, computed from the normalised features; without it
the input is the plain normalised features (the models before it load unchanged)."""
import os
import sys
import unittest

import torch

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "tools"))

from bpc_ref.phase import PARTS, PhaseExtractor  # noqa: E402

PARTS_IDX = {"left_up": [3, 4, 5], "right_up": [6, 7, 8, 9, 10, 11], "left_low": [12, 13, 14],
             "right_low": [15, 16, 17], "trunk": [0, 1, 2, 18, 19, 20]}
PAE = {"hidden": 4, "channels": 2, "window": 5, "fps": 20, "norm": "none"}


class RootRelativeInputTests(unittest.TestCase):
    def test_joint_velocity_relative_to_the_root(self):
        g = torch.Generator().manual_seed(0)
        mean, std = torch.randn(22, generator=g), 0.5 + torch.rand(22, generator=g)
        raw = torch.randn(1, 7, 22, generator=g, dtype=torch.float64)
        feats = ((raw - mean) / std).float()
        ext = PhaseExtractor({"parts": PARTS_IDX, "with_offset": False, "pae": PAE, "root_relative": [0, 1, 2]})
        ext.set_input_stats(mean, std)
        for p in PARTS:
            idx = PARTS_IDX[p]
            want = (raw[..., idx] - raw[..., [c % 3 for c in range(len(idx))]]) / std[idx].double()
            self.assertLess(float((ext.part_input(feats, p).double() - want).abs().max()), 1e-5, p)
        # the root's own channels (trunk 0-2) are then zero
        self.assertLess(float(ext.part_input(feats, "trunk")[..., :3].abs().max()), 1e-5)
        # saved with the weights, so an exported extractor reads them back
        self.assertIn("ref_scale_left_up", ext.state_dict())

    def test_plain_input_is_unchanged(self):
        ext = PhaseExtractor({"parts": PARTS_IDX, "with_offset": False, "pae": PAE})
        ext.set_input_stats(torch.zeros(22), torch.ones(22))  # no-op without root_relative
        feats = torch.randn(2, 6, 22)
        self.assertTrue(torch.equal(ext.part_input(feats, "right_up"), feats[..., PARTS_IDX["right_up"]]))
        self.assertNotIn("ref_scale_left_up", ext.state_dict())

    def test_bad_reference(self):
        with self.assertRaises(ValueError):
            PhaseExtractor({"parts": PARTS_IDX, "with_offset": False, "pae": PAE, "root_relative": [0, 1]})


if __name__ == "__main__":
    unittest.main()
