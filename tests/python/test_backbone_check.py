"""bpc_ref.backbone_check's gait-band measure: a token sequence oscillating in the band scores near 1, a slow drift
and white noise score low; the wave-return measure at noise level 0 is the VAE's round trip."""
import json
import os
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


class RenoisedSamplerTests(unittest.TestCase):
    def test_rho_zero_is_euler_and_a_point_mass_is_reached_at_any_rho(self):
        import torch
        from bpc_ref.backbone_check import renoised_flow_sample
        from bpc_ref.schedule import flow_sample
        c = torch.tensor([[0.5, -1.0, 2.0]], dtype=torch.float64)
        # a toy field: the exact velocity towards the point mass c for the conditional branch, a damped one for
        # the unconditional (so that guidance matters)
        v_fn = lambda z, t, cond: (z - c) / t if cond else 0.5 * (z - c) / t
        z0 = torch.randn((1, 3), generator=torch.Generator().manual_seed(0), dtype=torch.float64)
        euler = flow_sample(v_fn, z0.clone(), num_steps=7, guidance=2.0)
        same = renoised_flow_sample(v_fn, z0.clone(), 7, 2.0, 0.0, torch.Generator().manual_seed(1))
        torch.testing.assert_close(same, euler, rtol=0, atol=1e-12)
        exact = lambda z, t, cond: (z - c) / t
        for rho in (0.0, 0.3, 1.0):
            out = renoised_flow_sample(exact, z0.clone(), 5, 2.5, rho, torch.Generator().manual_seed(2))
            torch.testing.assert_close(out, c, rtol=0, atol=1e-12)
        # late guidance as the library's flow_sample has it (rho 0)
        ref = flow_sample(v_fn, z0.clone(), num_steps=7, guidance=2.0, late_guidance=4.0, late_t=0.5)
        late = renoised_flow_sample(v_fn, z0.clone(), 7, 2.0, 0.0, torch.Generator().manual_seed(1), (4.0, 0.5))
        torch.testing.assert_close(late, ref, rtol=0, atol=1e-12)
        self.assertGreater(float((late - euler).abs().max()), 1e-3)


class ArgumentTests(unittest.TestCase):
    def test_guidance_needs_renoise_and_numbers(self):
        import contextlib
        import io
        from bpc_ref.backbone_check import main
        for argv, msg in ((["--guidance", "2.5,8"], "goes with --renoise"),
                          (["--renoise", "0", "--guidance", "2.5,x"], "comma-separated list"),
                          (["--renoise", "0", "--guidance", "-1"], ">= 0"),
                          (["--late", "8,0.6"], "goes with --renoise"),
                          (["--renoise", "0", "--late", "8,1.5"], "T in [0, 1]")):
            err = io.StringIO()
            with self.assertRaises(SystemExit), contextlib.redirect_stderr(err):
                main(argv + ["--model", "/nonexistent"])  # refused before the model is read
            self.assertIn(msg, err.getvalue())


if __name__ == "__main__":
    unittest.main()


CACHE = os.path.join(os.path.dirname(__file__), "..", "..", "cache", "motion")
MODEL = os.path.join(os.path.dirname(__file__), "..", "..", "data", "model")


@unittest.skipUnless(os.path.exists(os.path.join(CACHE, "meta.json")), "no dataset cache")
class WaveReturnTests(unittest.TestCase):
    def test_level_zero_is_the_vae_round_trip(self):
        import torch
        from bpc_ref import train as T
        from bpc_ref.backbone_check import wave_return
        from bpc_ref.evaluate_vae import WAVE_HAND, fast_motion
        from bpc_ref.features import recover_from_ric
        from bpc_ref.pipeline import Model
        torch.set_num_threads(1)
        m = Model(MODEL)
        res = wave_return(m, CACHE, levels=(0.0, 0.3), max_clips=3)
        self.assertEqual(sorted(res), ["real", "t0=0.00", "t0=0.30"])
        self.assertEqual({r["clips"] for r in res.values()}, {3})
        # t0 = 0 calls no denoiser: the waving hand of each clip's encode -> decode, computed here directly
        data = T.MotionData(CACHE, "test")
        joints = json.load(open(os.path.join(os.path.dirname(__file__), "..", "..", "data", "skeleton.json")))["joints"]
        mean, std = torch.from_numpy(data.mean).double(), torch.from_numpy(data.std).double()
        sizes = []
        for i, c in enumerate(data.clips):
            if c["content"] in WAVE_HAND and not c.get("mirrored") and len(sizes) < 3:
                x = data.feats[i][None].to(m.dtype)
                with torch.no_grad():
                    mu, _ = m.vae.encode(x)
                    y = m.vae.decode(mu, x.shape[1])[0].double() * std + mean
                sizes.append(fast_motion(recover_from_ric(y).numpy(), joints.index(WAVE_HAND[c["content"]]))[0])
        self.assertAlmostEqual(res["t0=0.00"]["fast_cm"], round(100 * float(np.median(sizes)), 1), places=1)
        for r in res.values():
            self.assertGreaterEqual(r["share_waving"], 0.0)
            self.assertLessEqual(r["share_waving"], 1.0)
