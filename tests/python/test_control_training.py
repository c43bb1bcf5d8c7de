"""Stage II pieces of issue 10: the paired edit loss (train.paired_edit_loss) and the probe's lag measure."""
import random
import types
import unittest

import numpy as np
import torch

torch.set_num_threads(1)

from bpc_ref.control_probe import _lag_cycles
from bpc_ref.models import Denoiser, PhaseControlNet
from bpc_ref.schedule import DDPMSchedule
from bpc_ref.train import paired_edit_loss

DCFG = dict(n_latent=4, latent_dim=8, d_model=16, n_heads=4, ff_size=32, n_layers=3, text_dim=8, time_dim=16,
            guidance_dim=0)


def tiny_pool(n_items=4, frames=40, seed=0):
    """Pool of 2 originals + 2 edited copies (edited = original + a fixed latent offset, other phase)."""
    g = torch.Generator().manual_seed(seed)
    mu = torch.randn(2, 4, 8, generator=g)
    mu = torch.cat([mu, mu + 0.3 * torch.randn(2, 4, 8, generator=g)])
    refs = [torch.randn(frames, 20, generator=g) for _ in range(n_items)]
    tmask = torch.ones(n_items, 4, dtype=torch.bool)
    lat = types.SimpleNamespace(mean=torch.zeros(4, 8), std=torch.ones(4, 8))
    embs = [torch.randn(1, 8, generator=g) for _ in range(2)]
    return mu, tmask, refs, lat, embs, [0, 1, 0, 1], [(2, 0), (3, 1)]


def controlnet():
    return PhaseControlNet({"denoiser": DCFG, "cond_hidden": 16,
                            "phase_encoder": {"phase_dim": 20, "channels": [8], "kernel": 3, "n_latent": 4,
                                              "latent_dim": 8}})


class PairedEditLossTests(unittest.TestCase):
    def test_is_one_when_the_prediction_ignores_the_edit(self):
        mu, tmask, refs, lat, embs, src, pairs = tiny_pool()
        torch.manual_seed(0)
        null = lambda z, t, e, residuals=None, tmask=None, guidance=None: torch.zeros_like(z)
        loss = paired_edit_loss(controlnet(), null, "flow", lat, mu, tmask, refs, embs, src, pairs,
                                DDPMSchedule(), 3.0, 0.0, random.Random(0))
        self.assertAlmostEqual(loss.item(), 1.0, places=5)

    def test_a_phase_blind_denoiser_gets_no_credit(self):
        # A real denoiser with the zero-initialised (residual-free) ControlNet ignores the phase: the loss must be
        # exactly 1 for it. (Sharing the noise instead of the noisy input let such a denoiser score ~0.)
        mu, tmask, refs, lat, embs, src, pairs = tiny_pool()
        torch.manual_seed(0)
        den = Denoiser(DCFG).eval()
        gden = Denoiser(dict(DCFG, guidance_dim=16)).eval()
        for kind, d in (("flow", den), ("lcm", gden)):
            cn = PhaseControlNet({"denoiser": d.cfg, "cond_hidden": 16,
                                  "phase_encoder": {"phase_dim": 20, "channels": [8], "kernel": 3, "n_latent": 4,
                                                    "latent_dim": 8}})
            cn.init_from_backbone(d)
            with torch.no_grad():
                loss = paired_edit_loss(cn, d, kind, lat, mu, tmask, refs, embs, src, pairs, DDPMSchedule(), 3.0,
                                        0.0, random.Random(0))
            self.assertAlmostEqual(loss.item(), 1.0, places=5, msg=kind)

    def test_reaches_the_zero_initialised_projections(self):
        mu, tmask, refs, lat, embs, src, pairs = tiny_pool()
        torch.manual_seed(0)
        den = Denoiser(DCFG).eval()
        cn = controlnet()
        cn.init_from_backbone(den)
        for kind in ("flow", "lcm"):
            cn.zero_grad()
            loss = paired_edit_loss(cn, den, kind, lat, mu, tmask, refs, embs, src, pairs, DDPMSchedule(), 3.0,
                                    0.0, random.Random(0))
            self.assertTrue(torch.isfinite(loss))
            loss.backward()
            g = sum(float(p.grad.abs().sum()) for p in cn.controlnet_blocks.parameters())
            self.assertGreater(g, 0.0, kind)


class LagTests(unittest.TestCase):
    def test_quarter_cycle_shift(self):
        fps, hz = 20.0, 1.0
        t = np.arange(120) / fps
        a = np.stack([np.sin(2 * np.pi * hz * t), np.cos(2 * np.pi * hz * t)], 1)
        b = np.stack([np.sin(2 * np.pi * hz * (t - 0.25)), np.cos(2 * np.pi * hz * (t - 0.25))], 1)
        self.assertAlmostEqual(_lag_cycles(a, b, hz, fps), 0.25, delta=0.03)
        self.assertAlmostEqual(_lag_cycles(b, a, hz, fps), -0.25, delta=0.03)
        self.assertAlmostEqual(_lag_cycles(a, a, hz, fps), 0.0, delta=1e-9)


if __name__ == "__main__":
    unittest.main()
