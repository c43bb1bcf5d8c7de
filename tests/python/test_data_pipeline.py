"""Quick checks of the data pipeline: `cd /work/main && /usr/bin/python3 -m unittest tests/python/test_data_pipeline.py`.

Synthetic tests always run; tests on real motion run when the data is found (env BPC_DATA or /tmp/bn).
"""
import os
import sys
import tempfile
import unittest

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "tools"))

import torch  # noqa: E402

torch.set_num_threads(1)

from bpc_ref import bvh, captions, dataset, features as ft  # noqa: E402
from bpc_ref.skeleton import load_skeleton  # noqa: E402

DATA = os.environ.get("BPC_DATA", "/tmp/bn")
HAVE_DATA = os.path.isdir(os.path.join(DATA, "Bandai-Namco-Research-Motiondataset-2"))


def synthetic_motion(skel, T=60, seed=0):
    """Smooth random local rotations + a curved root path, FK with the skeleton offsets."""
    rng = np.random.default_rng(seed)
    J = skel.n_joints
    t = np.linspace(0, 1, T)[:, None]
    amp = rng.uniform(-0.6, 0.6, (J, 3))
    freq = rng.uniform(0.5, 2.0, (J, 3))
    ang = amp[None] * np.sin(2 * np.pi * freq[None] * t[:, :, None] + rng.uniform(0, 6, (J, 3)))
    ang[:, 0] *= [0.2, 1.0, 0.2]     # mostly yaw on the root
    ang[:, 0, 1] += 2.0 * t[:, 0] + 0.7
    R = bvh.euler_to_matrix(ang, "ZXY", degrees=False)
    root = np.stack([np.sin(2 * t[:, 0]), 0.9 + 0.02 * np.sin(9 * t[:, 0]), 1.5 * t[:, 0]], -1) + [0.4, 0, -2]
    pos = ft.fk(skel, root, R)
    return pos, R


class TestSkeleton(unittest.TestCase):
    def test_layout(self):
        s = load_skeleton()
        self.assertEqual(s.n_joints, 21)
        self.assertEqual(s.names[0], "Hips")
        self.assertEqual(s.feature_dim, 257)
        end = 0
        for name, a, b in s.group_list:
            self.assertEqual(a, end, name)
            end = b
        self.assertEqual(end, 257)
        self.assertEqual(s.groups["root_rot6d"], slice(251, 257))
        for j, p in enumerate(s.parents):
            self.assertTrue(p < j)
        self.assertEqual([s.mirror[m] for m in s.mirror], list(range(21)))
        self.assertEqual(sorted(s.part("all")), list(range(21)))
        self.assertEqual(s.part("left_arm"), s.part("left_up"))
        # symmetric rest offsets (mirroring is exact)
        np.testing.assert_allclose(s.offsets[s.mirror] * [-1, 1, 1], s.offsets, atol=1e-6)
        perm = s.feature_mirror_perm
        np.testing.assert_array_equal(perm[perm], np.arange(257))


class TestFeatures(unittest.TestCase):
    def setUp(self):
        self.s = load_skeleton()
        self.pos, self.R = synthetic_motion(self.s)

    def test_euler_roundtrip(self):
        a = np.random.default_rng(1).uniform(-80, 80, (50, 3))
        np.testing.assert_allclose(bvh.matrix_to_euler_zxy(bvh.euler_to_matrix(a, "ZXY")), a, atol=1e-8)

    def test_recover_roundtrip(self):
        F = ft.motion_to_features(self.pos, self.R, self.s)
        self.assertEqual(F.shape, (self.pos.shape[0] - 1, 257))
        cp, cr = ft.canonicalize(self.pos, self.R, self.s)
        rec = ft.recover_from_ric(F.astype(np.float64), self.s)
        np.testing.assert_allclose(rec, cp[:-1], atol=1e-4)
        Rr = ft.features_to_local_rotations(F.astype(np.float64), self.s)
        np.testing.assert_allclose(Rr, cr[:-1], atol=1e-5)
        np.testing.assert_allclose(ft.fk(self.s, rec[:, 0], Rr), rec, atol=1e-4)
        # torch path, batched
        rt = ft.recover_from_ric(torch.from_numpy(F)[None], self.s)
        self.assertEqual(tuple(rt.shape), (1, F.shape[0], 21, 3))

    def test_canonical_frame0(self):
        cp, _ = ft.canonicalize(self.pos, self.R, self.s)
        self.assertAlmostEqual(float(cp[:, self.s.contact_joints, 1].min()), 0.0, places=9)
        np.testing.assert_allclose(cp[0, 0, [0, 2]], 0, atol=1e-9)
        self.assertAlmostEqual(float(ft.heading(cp[:1], self.s)[0]), 0.0, places=9)

    def test_mirror(self):
        F = ft.motion_to_features(self.pos, self.R, self.s)
        mp, mr = ft.mirror_motion(self.pos, self.R, self.s)
        np.testing.assert_allclose(ft.fk(self.s, mp[:, 0], mr), mp, atol=1e-6)
        np.testing.assert_allclose(ft.mirror_features(F, self.s), ft.motion_to_features(mp, mr, self.s),
                                   atol=1e-5)

    def test_6d(self):
        R = self.R[:5]
        np.testing.assert_allclose(ft.rot6d_to_mat(torch.from_numpy(ft.mat_to_6d(R))).numpy(), R, atol=1e-12)
        self.assertEqual(list(ft.mat_to_6d(np.eye(3))), [1, 0, 0, 0, 1, 0])


class TestBVHErrors(unittest.TestCase):
    def test_malformed_line(self):
        text = ("HIERARCHY\nROOT A\n{\n OFFSET 0 0 0\n CHANNELS 6 Xposition Yposition Zposition Zrotation "
                "Xrotation Yrotation\n End Site\n {\n  OFFSET 0 1 0\n }\n}\nMOTION\nFrames: 2\n"
                "Frame Time: 0.0333333\n0 0 0 0 0 0\n0 0 0 0 zz 0\n")
        with tempfile.NamedTemporaryFile("w", suffix=".bvh", delete=False) as f:
            f.write(text)
        try:
            with self.assertRaises(bvh.BVHError) as cm:
                bvh.read_bvh(f.name)
            self.assertIn(f"{f.name}:15", str(cm.exception))
            with open(f.name, "w") as g:
                g.write(text.replace("0 0 0 0 zz 0", "0 0 0"))
            with self.assertRaises(bvh.BVHError) as cm:
                bvh.read_bvh(f.name)
            self.assertIn(":15: expected 6 values", str(cm.exception))
        finally:
            os.unlink(f.name)
        with self.assertRaises(FileNotFoundError):
            bvh.read_bvh("/nonexistent/x.bvh")


class TestCaptions(unittest.TestCase):
    def test_captions(self):
        vocab = set(captions.vocabulary())
        for c in captions.CONTENT_PHRASES:
            for s in captions.STYLE_WORDS:
                caps = captions.captions_for(c, s)
                self.assertGreaterEqual(len(set(caps)), 4, (c, s))
                for cap in caps:
                    self.assertEqual(cap, cap.lower())
                    self.assertTrue(set(cap.split()) <= vocab, cap)
        self.assertEqual(captions.captions_for("dataset-2_walk", "dataset-2_normal"),
                         captions.captions_for("walk", "normal"))
        self.assertTrue(any("right" in c for c in captions.captions_for("wave-right-hand", "elderly")))


class TestSplitsWindows(unittest.TestCase):
    def test_split_and_windows(self):
        self.assertEqual(dataset.split_of("a/b/dataset-2_walk_normal_001.bvh"),
                         dataset.split_of("dataset-2_walk_normal_001"))
        self.assertEqual(dataset.windows(100, 196, 98), [0])
        w = dataset.windows(1267, 196, 98)
        self.assertEqual(w[0], 0)
        self.assertEqual(w[-1] + 197, 1267)

    def test_collate(self):
        b = [{"features": torch.ones(n, 257), "length": n, "caption": "x", "content": "walk", "style": "normal",
              "index": i} for i, n in enumerate((5, 9))]
        out = dataset.collate(b)
        self.assertEqual(tuple(out["features"].shape), (2, 9, 257))
        self.assertEqual(out["mask"].sum().item(), 14)
        self.assertTrue(torch.equal(out["padding_mask"], ~out["mask"]))


@unittest.skipUnless(HAVE_DATA, "motion data not found (set BPC_DATA)")
class TestRealData(unittest.TestCase):
    def test_real_clip(self):
        s = load_skeleton()
        path = os.path.join(DATA, "Bandai-Namco-Research-Motiondataset-2", "data",
                            "dataset-2_walk_normal_001.bvh")
        pos, R, offs = ft.load_bvh_motion(path, s)
        b = bvh.read_bvh(path)
        self.assertEqual(pos.shape[0], int(np.floor((b.n_frames - 1) / 1.5)) + 1)   # 30 -> 20 fps
        F = ft.motion_to_features(pos, R, s)
        rec = ft.recover_from_ric(F.astype(np.float64), s)
        cp, _ = ft.canonicalize(pos, R, s)
        np.testing.assert_allclose(rec, cp[:-1], atol=1e-4)
        Rr = ft.features_to_local_rotations(F.astype(np.float64), s)
        self.assertLess(np.abs(ft.fk(s, rec[:, 0], Rr) - rec).max(), 0.005)      # few mm
        head, hips = s.names.index("Head"), 0
        self.assertTrue(np.all(rec[:, head, 1] > rec[:, hips, 1] + 0.3))          # upright
        self.assertLess(rec[:, s.contact_joints, 1].min(), 0.01)
        self.assertGreater(rec[-1, 0, 2], 3.0)                                   # walks along +Z
        self.assertLess(abs(rec[-1, 0, 0]), 0.3 * rec[-1, 0, 2])

    def test_build_small(self):
        with tempfile.TemporaryDirectory() as d:
            meta = dataset.build(DATA, d, workers=1, limit=12)
            self.assertEqual(meta["n_files"], 12)
            clips = []
            for sp in dataset.SPLITS:
                clips += dataset.load_split(d, sp)
            self.assertTrue(all(c["features"].shape[1] == 257 for c in clips))
            tr = [sp for sp in dataset.SPLITS if dataset.load_split(d, sp)][0]
            ds = dataset.MotionDataset(d, tr, max_len=196)
            batch = dataset.collate([ds[0], ds[len(ds) - 1]])
            self.assertEqual(batch["features"].shape[-1], 257)


if __name__ == "__main__":
    unittest.main()
