"""Stage II pieces of issue 10: the paired edit loss (train.paired_edit_loss), the identity losses
(train.identity_loss / identity_loss_flow / own_edit_loss), the length-keeping shift (augment.edit_clip) and the
probe's lag measure."""
import random
import types
import unittest

import numpy as np
import torch

torch.set_num_threads(1)

from bpc_ref.control_probe import _lag_cycles
from bpc_ref.models import Denoiser, PhaseControlNet
from bpc_ref.schedule import DDPMSchedule
from bpc_ref.train import identity_loss, identity_loss_flow, own_edit_loss, paired_edit_loss, part_amplitude_error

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


def stub_latent_space(frames=40, seed=0):
    """A LatentSet / extractor stand-in: 4 tokens of 8, a fixed random 'decoder' and phase parameters that
    depend on the latent (so that the identity target's phase is a function of z_free, as in training)."""
    g = torch.Generator().manual_seed(seed)
    w = torch.randn(4 * 8, frames * 20, generator=g) * 0.1
    dec = lambda z, n, mask=None: (z.reshape(z.shape[0], -1) @ w).reshape(z.shape[0], frames, 20)
    lat = types.SimpleNamespace(mean=torch.zeros(4, 8), std=torch.ones(4, 8), decode=dec,
                                vae=types.SimpleNamespace(tokens_for=lambda n: 4))
    ext = types.SimpleNamespace(extract=lambda x: {"A": x[..., :10].reshape(*x.shape[:2], 5, 2).abs(),
                                                   "F": torch.ones(*x.shape[:2], 5, 2),
                                                   "S": x[..., 10:].reshape(*x.shape[:2], 5, 2),
                                                   "B": torch.zeros(*x.shape[:2], 5, 2)})
    embs = [torch.randn(2, 8, generator=g) for _ in range(3)]
    return lat, ext, embs


def backbone_pair(kind):
    torch.manual_seed(0)
    d = Denoiser(dict(DCFG, guidance_dim=16 if kind == "lcm" else 0)).eval()
    cn = PhaseControlNet({"denoiser": d.cfg, "cond_hidden": 16,
                          "phase_encoder": {"phase_dim": 20, "channels": [8], "kernel": 3, "n_latent": 4,
                                            "latent_dim": 8}})
    cn.init_from_backbone(d)
    return d, cn


def perturb_projections(cn, scale=0.05):
    with torch.no_grad():
        for p in cn.controlnet_blocks.parameters():
            p.add_(scale * torch.randn_like(p))


class IdentityLossTests(unittest.TestCase):
    """Control with the motion's own phase must reproduce the uncontrolled motion: the losses are exactly 0 for
    the zero-initialised ControlNet (no residuals), positive once its output projections move, and they reach
    those projections."""

    def check(self, loss_fn):
        lat, ext, embs = stub_latent_space()
        den, cn = backbone_pair(loss_fn.kind)
        with torch.no_grad():
            self.assertAlmostEqual(loss_fn(cn, den, lat, ext, embs, random.Random(0)).item(), 0.0, places=10)
        perturb_projections(cn)
        loss = loss_fn(cn, den, lat, ext, embs, random.Random(0))
        self.assertGreater(loss.item(), 1e-6)
        loss.backward()
        self.assertGreater(sum(float(p.grad.abs().sum()) for p in cn.controlnet_blocks.parameters()), 0.0)

    def test_lcm(self):
        f = lambda cn, den, lat, ext, embs, rng: identity_loss(cn, den, lat, ext, embs, [40], 3, DDPMSchedule(),
                                                               3.0, False, rng)
        f.kind = "lcm"
        self.check(f)

    def test_flow(self):
        f = lambda cn, den, lat, ext, embs, rng: identity_loss_flow(cn, den, lat, ext, embs, [40], 4, False, rng,
                                                                    3, 2.5)
        f.kind = "flow"
        self.check(f)

    def test_own_edit_loss(self):
        # pool of the backbone's own 1-step motions: the zero-initialised ControlNet reproduces z_free exactly
        # (identity 0) and ignores the edit (pair 1); a nudged one does neither.
        lat, ext, embs = stub_latent_space()
        den, cn = backbone_pair("lcm")
        sched, k = DDPMSchedule(), 3
        z_t = torch.randn(k, 4, 8)
        emb = torch.stack([e[0] for e in embs])
        from bpc_ref.schedule import lcm_boundary
        with torch.no_grad():
            eps = den(z_t, torch.full((k,), 799.0), emb, guidance=torch.full((k,), 3.0))
            a = sched.alphas_cumprod.float()[799]
            cs, co = lcm_boundary(799)
            z_free = co * (z_t - (1 - a).sqrt() * eps) / a.sqrt() + cs * z_t
        pool = {"z_T": list(z_t), "emb": list(emb), "z_free": list(z_free),
                "p_free": [torch.randn(40, 20) for _ in range(k)], "p_edit": [torch.randn(40, 20) for _ in range(k)],
                "delta": [0.1 * torch.randn(4, 8) for _ in range(k)],
                "f_delta": [0.1 * torch.randn(40, 20) for _ in range(k)]}
        with torch.no_grad():
            l_id, l_pair, l_feat = own_edit_loss(cn, den, pool, list(range(k)), sched, 3.0)
            self.assertEqual(l_feat.item(), 0.0)  # no decoder given: no feature term
            _, _, l_feat = own_edit_loss(cn, den, pool, list(range(k)), sched, 3.0, lat=lat)
        self.assertLess(l_id.item(), 1e-10)
        self.assertAlmostEqual(l_pair.item(), 1.0, places=5)
        self.assertAlmostEqual(l_feat.item(), 1.0, places=5)  # the decoded motions do not differ either
        perturb_projections(cn)
        with torch.no_grad():
            l_id, l_pair, l_feat = own_edit_loss(cn, den, pool, list(range(k)), sched, 3.0, lat=lat)
        self.assertGreater(l_id.item(), 1e-6)
        self.assertNotAlmostEqual(l_pair.item(), 1.0, places=3)
        self.assertNotAlmostEqual(l_feat.item(), 1.0, places=3)


class LengthKeepingShiftTests(unittest.TestCase):
    def test_shift_keeps_the_frames_and_moves_only_the_part(self):
        from bpc_ref import features as ft
        from bpc_ref.augment import JointClip, edit_clip, part_joints, PART_GROUPS
        from bpc_ref.skeleton import load_skeleton
        skel = load_skeleton()
        rng = np.random.default_rng(0)
        T, J = 50, skel.n_joints
        t = np.arange(T)[:, None, None] / 20.0
        ang = 0.3 * np.sin(2 * np.pi * 1.0 * t + rng.uniform(0, 6, (1, J, 3)))
        from bpc_ref import bvh
        R = bvh.euler_to_matrix(ang, "ZXY", degrees=False)
        root = np.stack([np.zeros(T), 0.9 * np.ones(T), 0.05 * np.arange(T)], -1)
        feats = ft.motion_to_features(ft.fk(skel, root, R), R, skel)
        clip = JointClip(feats, skel)
        out, span = edit_clip(clip, "right_up", "S", 0.25, part_freq_hz=1.0, keep_length=True)
        self.assertEqual(span, (0, len(feats)))
        self.assertEqual(out.shape, feats.shape)
        cropped, span_c = edit_clip(clip, "right_up", "S", 0.25, part_freq_hz=1.0)
        self.assertLess(span_c[1] - span_c[0], len(feats))       # the default crops (Stage II's own targets)
        same, _ = edit_clip(clip, "right_up", "A", 1.0)
        moved = JointClip(out, skel)
        base = JointClip(same, skel)
        part = part_joints(skel, PART_GROUPS["right_up"])
        rest = [j for j in range(J) if j not in part and j != 0]
        k = 5  # 0.25 cycles at 1 Hz and 20 fps
        dq = lambda a, b: np.abs(np.abs((a * b).sum(-1)) - 1).max()
        self.assertLess(dq(moved.quat[: T - k - 1, part], base.quat[k: T - 1, part]), 1e-4)
        self.assertLess(dq(moved.quat[:, rest], base.quat[:, rest]), 1e-4)
        self.assertGreater(dq(moved.quat[:, part], base.quat[:, part]), 1e-3)


class PartAmplitudeErrorTests(unittest.TestCase):
    def test_measures_the_lost_amplitude_in_metres_on_valid_frames(self):
        data = types.SimpleNamespace(mean=np.zeros(257, np.float32), std=np.full(257, 2.0, np.float32))
        t = torch.linspace(0, 6.28, 40)
        x = torch.zeros(1, 48, 257)
        x[0, :40, 4:64] = torch.sin(t)[:, None]          # normalised; x2 in metres
        x[0, 40:] = 100.0                                # padding: must not count
        mask = (torch.arange(48) < 40)[None]
        self.assertAlmostEqual(part_amplitude_error(x, x, mask, data).item(), 0.0, places=6)
        half = x.clone()
        half[0, :40, 4:64] *= 0.5
        err = part_amplitude_error(half, x, mask, data)
        std = float((2 * torch.sin(t)).std())
        self.assertAlmostEqual(err.item(), 0.5 * std, places=4)
        half.requires_grad_(True)
        part_amplitude_error(half, x, mask, data).backward()
        self.assertGreater(float(half.grad[0, :40, 4:64].abs().sum()), 0.0)
        self.assertEqual(float(half.grad[0, 40:].abs().sum()), 0.0)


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
