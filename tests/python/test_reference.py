"""Unit tests of the Python reference (phase edits, samplers, models). Run:
    PYTHONPATH=tools /usr/bin/python3 -m unittest discover -s tests/python
"""
import math
import unittest

import torch

torch.set_num_threads(1)

from bpc_ref.models import Denoiser, PhaseControlNet, MotionVAE, adaptive_avg_pool, centred_windows
from bpc_ref.phase import apply_edits, manifold, parse_edit, edit_weights, resolve_part, PARTS
from bpc_ref.rng import Rng
from bpc_ref.schedule import ddim_timesteps, DDPMSchedule, lcm_boundary, flow_sample

DCFG = dict(n_latent=4, latent_dim=8, d_model=16, n_heads=4, ff_size=32, n_layers=3, text_dim=8, time_dim=16,
            guidance_dim=0)


def params(t=30, k=2, seed=0):
    g = torch.Generator().manual_seed(seed)
    return {"A": torch.rand(t, 5, k, generator=g, dtype=torch.float64) + 0.5,
            "F": torch.rand(t, 5, k, generator=g, dtype=torch.float64) + 0.5,
            "S": torch.cumsum(torch.full((t, 5, k), 0.05, dtype=torch.float64), 0),
            "B": torch.rand(t, 5, k, generator=g, dtype=torch.float64)}


class PhaseTests(unittest.TestCase):
    def test_amplitude_edit_scales_only_the_part(self):
        p = params()
        e = apply_edits(p, [parse_edit("right_arm.A*=1.5")])
        r = PARTS.index("right_up")
        self.assertTrue(torch.allclose(e["A"][:, r], 1.5 * p["A"][:, r]))
        others = [i for i in range(5) if i != r]
        self.assertTrue(torch.equal(e["A"][:, others], p["A"][:, others]))

    def test_frequency_edit_reintegrates_phase(self):
        p = params()
        e = apply_edits(p, [parse_edit("legs.F*=0.5")])
        for part in resolve_part("legs"):
            i = PARTS.index(part)
            adv = e["S"][1:, i] - e["S"][:-1, i]
            self.assertTrue(torch.allclose(adv, torch.full_like(adv, 0.025)))
            self.assertTrue(torch.allclose(e["F"][:, i], 0.5 * p["F"][:, i]))

    def test_shift_in_range_with_blend(self):
        p = params()
        e = apply_edits(p, [parse_edit("trunk.S+=0.125@10:20:2")])
        d = (e["S"] - p["S"])[:, PARTS.index("trunk"), 0]
        self.assertAlmostEqual(d[15].item(), 0.125)
        self.assertAlmostEqual(d[0].item(), 0.0)
        self.assertTrue(0 < d[8].item() < 0.125)

    def test_offset_edit_needs_offset_model(self):
        with self.assertRaises(ValueError):
            apply_edits(params(), [parse_edit("trunk.B+=0.1")], with_offset=False)
        e = apply_edits(params(), [parse_edit("trunk.B+=0.1")], with_offset=True)
        self.assertEqual(manifold(e, True).shape, (30, 30))

    def test_bad_edits(self):
        for bad in ["tail.A*=2", "right_arm.A+=2", "right_arm.S*=2", "right_arm.A*=nan", "right_arm.Q*=2"]:
            with self.assertRaises(ValueError, msg=bad):
                parse_edit(bad)
        with self.assertRaises(ValueError):
            edit_weights(10, 5, 20)

    def test_manifold_layout(self):
        p = params()
        m = manifold(p)
        self.assertEqual(m.shape, (30, 20))
        a, s = p["A"][3, 2, 1], p["S"][3, 2, 1]
        self.assertAlmostEqual(m[3, (2 * 2 + 1) * 2].item(), (a * math.cos(2 * math.pi * s)).item())
        self.assertAlmostEqual(m[3, (2 * 2 + 1) * 2 + 1].item(), (a * math.sin(2 * math.pi * s)).item())


class SamplerTests(unittest.TestCase):
    def test_ddim_timesteps(self):
        ts = ddim_timesteps(50)
        self.assertEqual(ts[0], 981)
        self.assertEqual(ts[-1], 1)

    def test_schedule_endpoints(self):
        s = DDPMSchedule()
        self.assertAlmostEqual(s.abar(0).item(), 1 - 0.00085, places=9)
        self.assertLess(s.abar(999).item(), 0.01)

    def test_lcm_boundary_near_identity_at_t0(self):
        c_skip, c_out = lcm_boundary(0)
        self.assertEqual((c_skip, c_out), (1.0, 0.0))

    def test_flow_exact_for_constant_velocity(self):
        z = torch.ones(1, 2, 3)
        out = flow_sample(lambda zz, t, c: torch.full_like(zz, 2.0), z, num_steps=7, guidance=3.0)
        self.assertTrue(torch.allclose(out, z - 2.0))


class ModelTests(unittest.TestCase):
    def test_zero_init_controlnet_is_identity(self):
        torch.manual_seed(0)
        den = Denoiser(DCFG).eval()
        cn = PhaseControlNet({"denoiser": DCFG, "cond_hidden": 16,
                              "phase_encoder": {"phase_dim": 20, "channels": [8], "kernel": 3, "n_latent": 4,
                                                "latent_dim": 8}}).eval()
        cn.init_from_backbone(den)
        z, t, e = torch.randn(1, 4, 8), torch.tensor([500.0]), torch.randn(1, 8)
        ctrl = cn.control_embedding(torch.randn(1, 50, 20), torch.tensor([50]))
        res = cn(z, t, e, ctrl)
        self.assertTrue(all(torch.equal(r, torch.zeros_like(r)) for r in res))
        self.assertTrue(torch.equal(den(z, t, e, residuals=res), den(z, t, e)))

    def test_vae_masked_padding_matches_unpadded(self):
        for aligned in (False, True):
            with self.subTest(time_aligned=aligned):
                torch.manual_seed(0)
                vae = MotionVAE(dict(nfeats=10, d_model=16, n_heads=4, ff_size=32, n_layers=3, n_latent=3,
                                     latent_dim=4, max_frames=40, time_aligned=aligned)).eval()
                x = torch.randn(1, 20, 10)
                mu, _ = vae.encode(x)
                xp = torch.cat([x, torch.zeros(1, 5, 10)], 1)
                mask = torch.arange(25)[None] < 20
                mu_p, _ = vae.encode(xp, mask)
                self.assertTrue(torch.allclose(mu, mu_p, atol=1e-6))
                # decoding a padded batch: each clip's valid frames equal its own decode
                z = torch.randn(2, 3, 4)
                mask2 = torch.arange(25)[None] < torch.tensor([[25], [20]])
                y = vae.decode(z, 25, mask2)
                self.assertTrue(torch.allclose(y[1, :20], vae.decode(z[1:], 20)[0], atol=1e-5))
                self.assertTrue(torch.equal(y[1, 20:], torch.zeros(5, 10)))

    def test_time_alignment_is_a_convex_interpolation(self):
        from bpc_ref.models import time_alignment, time_pooling
        for frames, n in ((196, 16), (40, 16), (7, 3), (1, 4), (3, 8)):
            a, p = time_alignment(frames, n), time_pooling(frames, n)
            self.assertEqual(tuple(a.shape), (frames, n))
            self.assertTrue(torch.allclose(a.sum(1), torch.ones(frames, dtype=a.dtype)))
            self.assertTrue(torch.allclose(p.sum(1)[p.sum(1) > 0], torch.ones(1, dtype=p.dtype)))
            self.assertTrue(bool((a >= 0).all()))
        # a frame at a token centre takes that token alone: 8 frames, 4 tokens -> centres at 0.5, 2.5, ...
        a = time_alignment(8, 4)
        self.assertAlmostEqual(float(a[1, 0]), 0.75)
        self.assertAlmostEqual(float(a[1, 1]), 0.25)

    def test_time_invariant_layout_token_counts_and_centres(self):
        from bpc_ref.models import latent_tokens, time_alignment
        self.assertEqual([latent_tokens(t, 25, 8) for t in (1, 8, 9, 60, 120, 196)], [1, 1, 2, 8, 15, 25])
        self.assertEqual(latent_tokens(60, 16, 0), 16)  # the old layout: always n_latent
        # fixed duration: the token centres sit at 3.5, 11.5, ... whatever the clip length
        for frames in (60, 196):
            n = latent_tokens(frames, 25, 8)
            a = time_alignment(frames, n, 8)
            self.assertEqual(float(a[3, 0]), 1.0)  # frame 3 is (before) the first centre 3.5
            self.assertAlmostEqual(float(a[11, 1]), 0.9375)  # frame 11: u = 11.5 / 8 - 0.5 = 0.9375
        with self.assertRaises(ValueError):  # n_latent must be the count at max_frames
            MotionVAE(dict(nfeats=4, d_model=8, n_heads=2, ff_size=8, n_layers=1, n_latent=4, latent_dim=2,
                           max_frames=40, time_aligned=True, frames_per_token=8))

    def test_time_invariant_batch_equals_each_clip(self):
        """A padded batch of clips with different token counts gives each clip what it gives alone (VAE encode
        and decode, denoiser, ControlNet, phase encoder)."""
        torch.manual_seed(0)
        vae = MotionVAE(dict(nfeats=10, d_model=16, n_heads=4, ff_size=32, n_layers=3, n_latent=5, latent_dim=4,
                             max_frames=40, time_aligned=True, frames_per_token=8)).eval()
        lens = [40, 17]
        x = torch.randn(2, 40, 10)
        mask = torch.arange(40)[None] < torch.tensor(lens)[:, None]
        mu, _ = vae.encode(x, mask)
        self.assertEqual(tuple(mu.shape), (2, 5, 4))
        mu1, _ = vae.encode(x[1:, :17])
        self.assertEqual(mu1.shape[1], 3)
        self.assertTrue(torch.allclose(mu[1, :3], mu1[0], atol=1e-5))
        self.assertTrue(torch.equal(mu[1, 3:], torch.zeros(2, 4)))
        y = vae.decode(mu, 40, mask)
        self.assertTrue(torch.allclose(y[1, :17], vae.decode(mu1, 17)[0], atol=1e-5))
        with self.assertRaises(ValueError):
            vae.decode(mu1, 40)  # 3 tokens cannot decode 40 frames
        dcfg = dict(DCFG, n_latent=5)
        den = Denoiser(dcfg).eval()
        cn = PhaseControlNet({"denoiser": dcfg, "cond_hidden": 16,
                              "phase_encoder": {"phase_dim": 20, "channels": [8], "kernel": 3, "n_latent": 5,
                                                "latent_dim": 8, "frames_per_token": 8}}).eval()
        cn.init_from_backbone(den)
        for lin in cn.controlnet_blocks:
            torch.nn.init.normal_(lin.weight, std=0.1)
        z, t, e = torch.randn(2, 5, 8), torch.tensor([500.0, 500.0]), torch.randn(2, 8)
        tmask = vae.token_mask(lens, 5)
        phase = torch.randn(2, 40, 20)
        phase[1, 17:] = 0
        ctrl = cn.control_embedding(phase, torch.tensor(lens))
        ctrl1 = cn.control_embedding(phase[1:, :17], torch.tensor([17]))
        self.assertTrue(torch.allclose(ctrl[1, :3], ctrl1[0], atol=1e-5))
        res = cn(z, t, e, ctrl, tmask=tmask)
        out = den(z, t, e, residuals=res, tmask=tmask)
        res1 = cn(z[1:, :3], t[1:], e[1:], ctrl1)
        out1 = den(z[1:, :3], t[1:], e[1:], residuals=res1)
        self.assertTrue(torch.allclose(out[1, :3], out1[0], atol=1e-5))

    def test_pae_without_norm_follows_amplitude(self):
        """DeepPhase's LayerNorm over the window makes A blind to the motion's amplitude; norm 'none' does not."""
        from bpc_ref.models import PeriodicAutoencoder
        torch.manual_seed(0)
        x = torch.randn(3, 6, 41)
        for norm, follows in (("layer", False), ("none", True)):
            pae = PeriodicAutoencoder(dict(in_channels=6, hidden=8, channels=2, window=41, fps=20, norm=norm))
            with torch.no_grad():
                pae.enc_conv1.bias.zero_()
                pae.enc_conv2.bias.zero_()
                a1 = pae.parameters_of(pae.latent(x))[0]
                a2 = pae.parameters_of(pae.latent(2 * x))[0]
            ratio = float((a2 / a1).mean())
            if follows:
                self.assertAlmostEqual(ratio, 2.0, delta=0.3)
            else:
                self.assertAlmostEqual(ratio, 1.0, delta=1e-3)

    def test_pool_and_windows(self):
        x = torch.arange(10.0)[None]
        self.assertTrue(torch.allclose(adaptive_avg_pool(x, 3), torch.tensor([[1.5, 4.5, 7.5]])))
        w = centred_windows(torch.arange(5.0)[None, :, None], 3)
        self.assertEqual(w[0, 0, 0].tolist(), [0.0, 0.0, 1.0])
        self.assertEqual(w[0, 4, 0].tolist(), [3.0, 4.0, 4.0])


class RngTests(unittest.TestCase):
    def test_deterministic_and_normal(self):
        a, b = Rng(7).normal(20000), Rng(7).normal(20000)
        self.assertTrue((a == b).all())
        self.assertLess(abs(a.mean()), 0.03)
        self.assertLess(abs(a.std() - 1), 0.03)


if __name__ == "__main__":
    unittest.main()
