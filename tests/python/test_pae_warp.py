"""train.pae_window: the phase extractor's training window played `rate` times as fast (train.pae.time_warp).
Rate 1 is the plain edge-replicated window; a faster rate samples the clip at centre + k rate and scales the
velocity channels in raw units, so a sinusoidal displacement keeps its per-second velocity profile."""
import math
import os
import sys
import unittest

import torch

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "tools"))

from bpc_ref.train import pae_window  # noqa: E402


def clip(t_frames, hz, fps=20.0):
    """Features [T, 2]: channel 0 a position sin(2 pi hz t), channel 1 its per-frame velocity (displacement)."""
    t = torch.arange(t_frames, dtype=torch.float64) / fps
    pos = torch.sin(2 * math.pi * hz * t)
    vel = torch.cat([pos[1:] - pos[:-1], (pos[-1:] - pos[-2:-1])])
    return torch.stack([pos, vel], dim=1).float()


class PaeWindowTests(unittest.TestCase):
    def setUp(self):
        self.mean = torch.tensor([0.05])
        self.std = torch.tensor([0.2])
        self.vel = torch.tensor([1])

    def normalised(self, f):
        g = f.clone()
        g[:, 1] = (g[:, 1] - self.mean) / self.std
        return g

    def test_rate_one_is_the_plain_window(self):
        f = torch.randn(30, 4)
        for c in (0, 3, 15, 29):
            pos = torch.arange(c - 5, c + 6).clamp(0, 29)
            w = pae_window(f, c, 5, 1.0, self.mean, self.std, self.vel)
            self.assertTrue(torch.equal(w, f[pos]))

    def test_doubled_rate_is_the_clip_at_twice_the_frequency(self):
        slow, fast = clip(200, 0.5), clip(200, 1.0)
        w = pae_window(self.normalised(slow), 100, 10, 2.0, self.mean, self.std, self.vel)
        # positions of the faster clip around frame 50 (its time 2.5 s = the slow clip's 5 s)
        ref = fast[40:61]
        self.assertLess(float((w[:, 0] - ref[:, 0]).abs().max()), 1e-4)
        raw_vel = w[:, 1] * self.std + self.mean
        # per-frame displacement of the sped-up motion: exactly twice the slow clip's at the frames sampled
        self.assertLess(float((raw_vel - 2 * slow[80:121:2, 1]).abs().max()), 1e-5)
        # and as large as the faster clip's own (the forward differences sit half a frame apart: 2 %)
        self.assertAlmostEqual(float(raw_vel.std() / ref[:, 1].std()), 1.0, delta=0.02)

    def test_slowed_window_interpolates_and_stays_in_the_clip(self):
        f = self.normalised(clip(50, 1.0))
        w = pae_window(f, 48, 10, 0.5, self.mean, self.std, self.vel)
        self.assertEqual(tuple(w.shape), (21, 2))
        # the right end of the window is clamped to the last frame (edge replication)
        self.assertTrue(torch.allclose(w[-1, 0], f[-1, 0]))
        # frame 48 - 0.5 * 3 = 46.5: halfway between frames 46 and 47
        self.assertAlmostEqual(float(w[7, 0]), float(0.5 * (f[46, 0] + f[47, 0])), places=6)


if __name__ == "__main__":
    unittest.main()
