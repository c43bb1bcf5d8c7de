"""bpc_ref.backbone_check's gait-band measure: a token sequence oscillating in the band scores near 1, a slow drift
and white noise score low."""
import unittest

import numpy as np

from bpc_ref.backbone_check import gait_band, gait_band_fraction


class GaitBandTests(unittest.TestCase):
    def test_band(self):
        n = np.arange(25)[:, None]
        phases = np.linspace(0, 3, 16)[None]
        gait = np.cos(2 * np.pi * 0.375 * n + phases)          # 0.375 cycles per token, every channel
        drift = np.cos(2 * np.pi * 0.05 * n + phases)
        noise = np.random.default_rng(0).standard_normal((25, 16))
        self.assertGreater(gait_band_fraction(gait), 0.9)
        self.assertLess(gait_band_fraction(drift), 0.05)
        self.assertLess(gait_band_fraction(noise), 0.45)
        self.assertGreater(gait_band_fraction(noise), 0.15)

    def test_band_follows_token_duration(self):
        # the same 0.95 Hz gait: 0.38 cycles per token at 8 frames per token, 0.19 at 4 (49 tokens)
        self.assertEqual(gait_band(8), (0.3, 0.45))
        n = np.arange(49)[:, None]
        gait4 = np.cos(2 * np.pi * 0.95 * 4 / 20 * n + np.linspace(0, 3, 16)[None])
        self.assertGreater(gait_band_fraction(gait4, gait_band(4)), 0.9)
        self.assertLess(gait_band_fraction(gait4, gait_band(8)), 0.05)


if __name__ == "__main__":
    unittest.main()
