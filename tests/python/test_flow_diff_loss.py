"""train.token_difference_loss (train.flow.diff_weight): token-to-token differences of the clean-latent
prediction against the real latent's, over valid token pairs only."""
import os
import sys
import unittest

import torch

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "tools"))
from bpc_ref.train import token_difference_loss  # noqa: E402


class TokenDifferenceLoss(unittest.TestCase):
    def setUp(self):
        g = torch.Generator().manual_seed(0)
        self.z0 = torch.randn(3, 10, 4, generator=g)
        self.mask = torch.ones(3, 10, dtype=torch.bool)

    def test_a_constant_offset_costs_nothing(self):
        # the loss sees only how the latent changes from token to token
        self.assertAlmostEqual(token_difference_loss(self.z0 + 2.5, self.z0, self.mask).item(), 0.0, places=6)

    def test_a_smoothed_latent_is_penalised(self):
        smooth = self.z0.mean(dim=1, keepdim=True).expand_as(self.z0)  # every token the mean: no fast motion
        d = self.z0[:, 1:] - self.z0[:, :-1]
        self.assertAlmostEqual(token_difference_loss(smooth, self.z0, self.mask).item(), (d ** 2).mean().item(), places=5)

    def test_padding_tokens_are_ignored(self):
        mask = self.mask.clone()
        mask[:, 6:] = False
        x = self.z0.clone()
        x[:, 6:] += torch.randn(3, 4, 4)  # anything beyond the valid tokens, including the pair (5, 6)
        self.assertAlmostEqual(token_difference_loss(x, self.z0, mask).item(), 0.0, places=6)


if __name__ == "__main__":
    unittest.main()
