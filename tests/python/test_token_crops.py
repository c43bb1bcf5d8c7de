"""Token crops of the backbone's training latents (train.LatentSet.crop, train.flow.crop_prob): a crop is a run of
a clip's own valid tokens moved to the start, normalised at its new token positions."""
import random
import unittest

import torch

torch.set_num_threads(1)

from bpc_ref.train import LatentSet


def latent_set(n=12, d=3, seed=0):
    g = torch.Generator().manual_seed(seed)
    ls = LatentSet.__new__(LatentSet)  # no VAE: only the per-position statistics are used
    ls.mean, ls.std = torch.randn(n, d, generator=g), 0.5 + torch.rand(n, d, generator=g)
    return ls


class TokenCrops(unittest.TestCase):
    def test_a_crop_is_a_run_of_the_clip_renormalised(self):
        ls = latent_set()
        g = torch.Generator().manual_seed(1)
        raw = torch.randn(5, 12, 3, generator=g)
        valid = [12, 12, 9, 11, 12]
        tmask = torch.zeros(5, 12, dtype=torch.bool)
        for i, v in enumerate(valid):
            tmask[i, :v] = True
        z = ((raw - ls.mean) / ls.std) * tmask[..., None]
        zc, mc = ls.crop(z, tmask, 1.0, 4, random.Random(3))
        back = zc * ls.std[:zc.shape[1]] + ls.mean[:zc.shape[1]]
        for i, v in enumerate(valid):
            length = int(mc[i].sum())
            self.assertGreaterEqual(length, 4)
            self.assertLessEqual(length, v)
            self.assertTrue(bool(mc[i, :length].all()))
            # the crop's raw latent is a contiguous run of the clip's valid tokens
            starts = [a for a in range(v - length + 1) if torch.allclose(back[i, :length], raw[i, a:a + length], atol=1e-5)]
            self.assertEqual(len(starts), 1, "sample %d" % i)
            self.assertEqual(float(zc[i, length:].abs().sum()), 0.0)  # masked rows are zero
        self.assertLess(int(mc.sum()), sum(valid))  # something was cut

    def test_off_leaves_the_batch_and_the_random_stream(self):
        ls = latent_set()
        z, tmask = torch.randn(2, 12, 3), torch.ones(2, 12, dtype=torch.bool)
        rng = random.Random(7)
        zc, mc = ls.crop(z, tmask, 0.0, 4, rng)
        self.assertIs(zc, z)
        self.assertIs(mc, tmask)
        self.assertEqual(rng.random(), random.Random(7).random())


if __name__ == "__main__":
    unittest.main()
