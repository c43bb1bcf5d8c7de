"""train.init_positions_: the backbone stages' "positions" option (issue 9: backbones blind to token order)."""
import math
import unittest

import torch

from bpc_ref.models import Denoiser
from bpc_ref.train import init_positions_

CFG = dict(n_latent=5, latent_dim=4, d_model=8, n_heads=2, ff_size=16, n_layers=3, text_dim=4, time_dim=8,
           guidance_dim=0)


class PositionInitTests(unittest.TestCase):
    def test_sinusoid_table(self):
        den = Denoiser(CFG)
        init_positions_(den, {"positions": "sinusoid", "positions_max_period": 100.0})
        q = den.query_pos.detach()
        self.assertEqual(tuple(q.shape), (7, 8))  # 5 latent tokens + time + text
        # row p: [cos(p w_k), sin(p w_k)] with w_k = 100^(-k / 4), k = 0..3 (timestep_sinusoid, flipped)
        for p in (0, 3, 6):
            for k in range(4):
                w = math.exp(-math.log(100.0) * k / 4)
                self.assertAlmostEqual(q[p, k].item(), math.cos(p * w), places=5)
                self.assertAlmostEqual(q[p, 4 + k].item(), math.sin(p * w), places=5)
        self.assertTrue(den.query_pos.requires_grad)  # still trained
        # every position distinct, so the tokens' order is visible to attention
        d = torch.cdist(q, q) + torch.eye(7) * 1e3
        self.assertGreater(d.min().item(), 0.1)

    def test_random_is_the_default_and_unknown_is_an_error(self):
        den = Denoiser(CFG)
        before = den.query_pos.detach().clone()
        init_positions_(den, {})
        self.assertTrue(torch.equal(before, den.query_pos.detach()))
        with self.assertRaises(ValueError) as e:
            init_positions_(den, {"positions": "learned"})
        self.assertIn("positions", str(e.exception))


if __name__ == "__main__":
    unittest.main()
