"""pipeline.inpaint_weights: the known latent's weight in each of a window's known tokens after sampling
(GenerateParams::inpaint_ramp in C++; the golden e2e_windowed case flow3_ramp1_150 checks the two agree)."""
import os
import sys
import unittest

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "tools"))

from bpc_ref.pipeline import inpaint_weights  # noqa: E402


class InpaintWeightsTests(unittest.TestCase):
    def test_no_ramp_keeps_every_known_token(self):
        self.assertEqual(inpaint_weights(8, 0), [1.0] * 8)

    def test_ramp_blends_the_last_tokens_down_linearly(self):
        w = inpaint_weights(8, 3)
        self.assertEqual(w[:5], [1.0] * 5)
        for got, want in zip(w[5:], [0.75, 0.5, 0.25]):
            self.assertAlmostEqual(got, want)

    def test_ramp_longer_than_the_known_tokens_lowers_them_all(self):
        w = inpaint_weights(2, 6)
        self.assertAlmostEqual(w[0], 2 / 7)
        self.assertAlmostEqual(w[1], 1 / 7)


if __name__ == "__main__":
    unittest.main()
