"""Tests of the evaluation metrics: `cd /work/main && /usr/bin/python3 -m unittest tests/python/test_metrics.py`.

Synthetic embeddings / motions where the right answer is known; the evaluator tests run on a tiny randomly
initialised model (no data needed); a check of the shipped weights runs when data/evaluator exists.
"""
import json
import os
import sys
import tempfile
import unittest

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "tools"))

import torch  # noqa: E402

torch.set_num_threads(1)

from bpc_ref import control_metrics as C  # noqa: E402
from bpc_ref import evaluate_vae as V  # noqa: E402
from bpc_ref import evaluator as E  # noqa: E402
from bpc_ref import metrics as M  # noqa: E402
from bpc_ref.features import motion_to_features  # noqa: E402
from bpc_ref.skeleton import REPO_ROOT, load_skeleton  # noqa: E402


class TestEmbeddingMetrics(unittest.TestCase):
    def setUp(self):
        self.rng = np.random.default_rng(0)

    def test_fid_identical_and_shifted(self):
        x = self.rng.normal(size=(2000, 16))
        self.assertLess(M.fid(x, x), 1e-8)
        # Gaussians with known stats: same covariance, mean shift 3 along one axis -> FID 9
        self.assertAlmostEqual(M.frechet_distance(np.zeros(4), np.eye(4), np.r_[3.0, 0, 0, 0], np.eye(4)), 9.0,
                               places=9)
        # covariances I and 4I in d dims: tr(I + 4I - 2*2I) = d
        self.assertAlmostEqual(M.frechet_distance(np.zeros(5), np.eye(5), np.zeros(5), 4 * np.eye(5)), 5.0,
                               places=9)
        # non-commuting covariances: compare with the scipy-free formula on a random pair
        A = self.rng.normal(size=(6, 6))
        B = self.rng.normal(size=(6, 6))
        s1, s2 = A @ A.T, B @ B.T
        w, V = np.linalg.eig(s1 @ s2)            # eigenvalues of S1 S2 are real and >= 0
        ref = np.trace(s1) + np.trace(s2) - 2 * np.sqrt(np.maximum(w.real, 0)).sum()
        self.assertAlmostEqual(M.frechet_distance(np.zeros(6), s1, np.zeros(6), s2), ref, places=6)

    def test_fid_two_samples_of_one_distribution_small(self):
        x = self.rng.normal(size=(4000, 8))
        self.assertLess(M.fid(x[:2000], x[2000:]), 0.05)
        self.assertGreater(M.fid(x[:2000], x[2000:] + 1.0), 7.0)

    def test_r_precision_matched_and_shuffled(self):
        n, d = 32 * 40, 64
        m = self.rng.normal(size=(n, d))
        rp = M.r_precision(m + 1e-3 * self.rng.normal(size=(n, d)), m, 3, rng=self.rng)
        np.testing.assert_allclose(rp, [1, 1, 1])
        rp = M.r_precision(m, m, 3, rng=self.rng, query="motion")
        np.testing.assert_allclose(rp, [1, 1, 1])
        # unrelated texts: chance = k / 32
        vals = np.mean([M.r_precision(self.rng.normal(size=(n, d)), m, 3, rng=self.rng) for _ in range(10)], 0)
        np.testing.assert_allclose(vals, np.array([1, 2, 3]) / 32, atol=0.01)

    def test_r_precision_drops_incomplete_group_and_requires_32(self):
        m = self.rng.normal(size=(40, 4))
        self.assertEqual(M.r_precision(m, m, 1).shape, (1,))
        with self.assertRaises(ValueError):
            M.r_precision(m[:31], m[:31])

    def test_mm_dist_diversity_multimodality(self):
        t = np.zeros((100, 3))
        m = np.zeros((100, 3))
        m[:, 0] = 2.0
        self.assertAlmostEqual(M.mm_dist(t, m), 2.0)
        # points on two antipodal spots at distance 2: a random pair is far with prob ~1/2
        x = np.zeros((1000, 2))
        x[500:, 0] = 2.0
        self.assertAlmostEqual(M.diversity(x, rng=self.rng), 1.0, delta=0.25)
        self.assertEqual(M.diversity(np.ones((400, 5))), 0.0)
        g = np.zeros((20, 30, 4))
        self.assertEqual(M.multimodality(g), 0.0)
        g[:, 15:, 1] = 3.0        # half of each text's generations 3 apart
        # the index draw is shared by all texts (as T2M), so average over draws: P(different halves) = 1/2
        self.assertAlmostEqual(np.mean([M.multimodality(g, rng=self.rng) for _ in range(200)]), 1.5, delta=0.15)

    def test_repeat_ci(self):
        res = M.repeat(lambda r: {"a": float(r % 2)}, 20)
        self.assertAlmostEqual(res["a"][0], 0.5)
        self.assertAlmostEqual(res["a"][1], 1.96 * 0.5 / np.sqrt(20))

    def test_run_protocol_real_like(self):
        m = self.rng.normal(size=(320, 8))
        res = M.run_protocol(lambda r: m + 0.01 * self.rng.normal(size=m.shape), lambda r: m, m, times=3,
                             mm_fn=lambda r: np.stack([m[:10], m[:10] + 1.0], 1))
        self.assertAlmostEqual(res["r_precision_top1"][0], 1.0)
        self.assertLess(res["fid"][0], 1e-8)
        # 2 generations sqrt(8) apart; a drawn pair is either (0,1)/(1,0) or the same generation twice
        self.assertTrue(0.0 <= res["multimodality"][0] <= np.sqrt(8) + 1e-9)
        self.assertIn("±", M.format_row("x", res))


def sine_motion(skel, part, freq=1.2, amp=0.1, T=121, walk=0.0, axis=1):
    """Rest-pose positions (FK of the offsets, identity rotations) with the part's joints (all but the
    torso-attached face joints move the same way) oscillating along `axis`; optional forward translation."""
    J = skel.n_joints
    rest = np.zeros((J, 3))
    for j in range(1, J):
        rest[j] = rest[skel.parents[j]] + skel.offsets[j]
    rest[:, 1] += 1.0
    t = np.arange(T) / skel.fps
    pos = np.repeat(rest[None], T, 0)
    pos[:, :, 2] += walk * t[:, None]
    js = skel.part(part) if part else []
    if isinstance(amp, (int, float)):
        amp = [amp]
        freq = [freq]
    for a, f in zip(amp, freq):
        for j in js:
            pos[:, j, axis] += a * np.sin(2 * np.pi * f * t + 0.3)
    return pos


class TestControlMetrics(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.skel = load_skeleton()

    def feats(self, pos):
        rots = np.repeat(np.eye(3)[None, None], pos.shape[0], 0).repeat(self.skel.n_joints, 1)
        return motion_to_features(pos, rots, self.skel)

    def test_frequency_1p2_hz(self):
        for part in ("left_up", "right_low", "trunk"):
            for T in (61, 121, 197):
                pos = sine_motion(self.skel, part, 1.2, T=T)
                self.assertAlmostEqual(C.dominant_frequency(pos, part, self.skel), 1.2, delta=0.1, msg=(part, T))
        # features path, with a walking translation (trend) and from the recovered positions
        pos = sine_motion(self.skel, "left_up", 1.2, walk=1.2)
        self.assertAlmostEqual(C.dominant_frequency(self.feats(pos), "left_up", self.skel), 1.2, delta=0.1)
        self.assertAlmostEqual(C.dominant_frequency(pos, "left_up", self.skel), 1.2, delta=0.1)
        # two components: the stronger one wins; doubling the frequency -> ratio 2
        pos2 = sine_motion(self.skel, "left_up", [0.8, 2.5], [0.1, 0.03])
        self.assertAlmostEqual(C.dominant_frequency(pos2, "left_up", self.skel), 0.8, delta=0.1)
        r = C.response_ratio(sine_motion(self.skel, "legs", 2.0), sine_motion(self.skel, "legs", 1.0), "legs",
                             "frequency", self.skel)
        self.assertAlmostEqual(r, 2.0, delta=0.1)
        self.assertTrue(np.isnan(C.dominant_frequency(sine_motion(self.skel, None), "left_up", self.skel)))

    def test_amplitude_ratio_and_units(self):
        ref = sine_motion(self.skel, "right_up", 1.0, 0.1)
        ed = sine_motion(self.skel, "right_up", 1.0, 0.2)
        self.assertAlmostEqual(C.response_ratio(ed, ref, "right_up", "amplitude", self.skel), 2.0, delta=0.02)
        self.assertAlmostEqual(C.response_ratio(self.feats(ed), self.feats(ref), "right_arm", "amplitude",
                                                self.skel), 2.0, delta=0.02)
        # RMS speed of a*sin(2 pi f t): a * 2 pi f / sqrt(2) (finite differences: within 2 %)
        self.assertAlmostEqual(C.amplitude(ref, "right_up", self.skel), 0.1 * 2 * np.pi / np.sqrt(2), delta=0.01)
        # walking translation dilutes the ratio unless relative_to_root
        refw = sine_motion(self.skel, "right_up", 1.0, 0.1, walk=1.5)
        edw = sine_motion(self.skel, "right_up", 1.0, 0.2, walk=1.5)
        self.assertLess(C.response_ratio(edw, refw, "right_up", "amplitude", self.skel), 1.3)
        self.assertAlmostEqual(C.response_ratio(edw, refw, "right_up", "amplitude", self.skel,
                                                relative_to_root=True), 2.0, delta=0.02)

    def test_features_and_positions_agree(self):
        pos = sine_motion(self.skel, "left_low", 1.3, 0.05, walk=1.0)
        np.testing.assert_allclose(C.joint_velocities(self.feats(pos), self.skel),
                                   C.joint_velocities(pos, self.skel), atol=1e-4)

    def test_locality(self):
        ref = sine_motion(self.skel, "left_up", 1.0, 0.1)
        ed = sine_motion(self.skel, "left_up", 1.0, 0.2)
        self.assertLess(C.locality(ed, ref, "left_up", self.skel), 1e-9)
        self.assertEqual(sorted(C.unedited_parts("left_up", self.skel)), ["left_low", "right_low", "right_up",
                                                                           "trunk"])
        self.assertEqual(C.unedited_parts("all", self.skel), [])
        self.assertTrue(np.isnan(C.locality(ed, ref, "all", self.skel)))
        # the whole body changes the same way -> locality 1
        ed_all = ref.copy()
        ed_all[:, :, 1] += 0.05 * np.sin(np.arange(len(ref)) / 3.0)[:, None]
        self.assertAlmostEqual(C.locality(ed_all, ref, "left_up", self.skel), 1.0, places=6)

    def test_aggregate_response(self):
        recs = [{"case": c, "scale": 1.5, "ratio": r} for c, r in (("a", 1.4), ("a", 1.6), ("b", 1.2))]
        recs.append({"case": "b", "scale": 1.5, "ratio": float("nan")})
        agg = C.aggregate_response(recs)[1.5]
        self.assertAlmostEqual(agg["mean"], 1.35)
        self.assertAlmostEqual(agg["std"], 0.15)
        self.assertEqual((agg["n_cases"], agg["n_samples"]), (2, 3))


class TestEvaluatorPlumbing(unittest.TestCase):
    """Tiny random evaluator: shapes, padding invariance, save/load round trip, generated-dir driver."""

    @classmethod
    def setUpClass(cls):
        skel = load_skeleton()
        cfg = dict(E.DEFAULTS, word_dim=8, text_hidden=8, conv_dim=8, motion_hidden=8, embed_dim=6)
        cfg["vocab"] = E.build_vocab(["a person walks forward", "someone waves the right hand"])
        cfg["motion_dims"] = E.motion_input_dims(skel)
        torch.manual_seed(0)
        cls.ev = E.Evaluator(cfg, np.zeros(skel.feature_dim), np.ones(skel.feature_dim))
        cls.rng = np.random.default_rng(0)
        cls.D = skel.feature_dim

    def test_shapes_norm_and_padding(self):
        feats = [self.rng.normal(size=(L, self.D)).astype(np.float32) for L in (24, 60, 196)]
        m = self.ev.embed_motions(feats)
        self.assertEqual(m.shape, (3, 6))
        np.testing.assert_allclose(np.linalg.norm(m, axis=1), 10.0, rtol=1e-5)
        alone = np.concatenate([self.ev.embed_motions([f]) for f in feats])
        np.testing.assert_allclose(m, alone, atol=1e-5)        # padding does not leak in
        t = self.ev.embed_texts(["a person walks forward", "A man jumps!"])
        self.assertEqual(t.shape, (2, 6))
        self.assertIn("jumps", self.ev.unknown_words)

    def test_save_load_and_generated_dir(self):
        with tempfile.TemporaryDirectory() as d:
            self.ev.save(os.path.join(d, "w"))
            ev2 = E.load_evaluator(os.path.join(d, "w"))
            f = self.rng.normal(size=(50, self.D)).astype(np.float32)
            np.testing.assert_allclose(ev2.embed_motions([f]), self.ev.embed_motions([f]), atol=1e-6)
            g = os.path.join(d, "gen")
            os.makedirs(g)
            recs = []
            for i in range(140):
                np.save(os.path.join(g, f"{i:04d}.npy"), self.rng.normal(size=(30 + i, self.D)).astype(np.float32))
                recs.append({"file": f"{i:04d}.npy", "caption": "a person walks forward", "text_id": f"t{i % 5}",
                             "repeat": i % 2, "mm": i >= 128})
            with open(os.path.join(g, "captions.json"), "w") as fh:
                json.dump(recs, fh)
            loaded = E.load_generated(g)
            real = [{"features": self.rng.normal(size=(40, self.D)).astype(np.float32)} for _ in range(40)]
            res = E.evaluate_generated(loaded, ev2, real, times=2)
            for k in ("r_precision_top1", "fid", "mm_dist", "diversity", "multimodality"):
                self.assertIn(k, res)
                self.assertTrue(np.isfinite(res[k][0]))


WEIGHTS = os.path.join(REPO_ROOT, "data", "evaluator")


@unittest.skipUnless(os.path.exists(os.path.join(WEIGHTS, "config.json")), "no trained evaluator")
class TestShippedEvaluator(unittest.TestCase):
    def test_loads_and_separates_captions(self):
        ev = E.load_evaluator(WEIGHTS)
        t = ev.embed_texts(["a person walks forward", "someone walks forward", "a man waves the right hand"])
        d = M.euclidean_distance_matrix(t, t)
        self.assertLess(d[0, 1], d[0, 2])        # paraphrases closer than another action


if __name__ == "__main__":
    unittest.main()


class TestCheckMotion(unittest.TestCase):
    """bpc_ref.check_motion on synthetic trajectories with known answers."""

    def test_waving_hand_and_walking_root(self):
        from bpc_ref import check_motion as K
        joints = ["Hips", "Hand_L", "Hand_R", "Foot_L", "Foot_R"]
        fps, T = 20.0, 100
        t = np.arange(T) / fps
        p = np.zeros((T, len(joints), 3))
        p[:, 0, 2] = 1.2 * t                       # root walks along +Z at 1.2 m/s
        p[:, 1:] += p[:, :1]                       # everything else rides along
        p[:, 2, 0] += 0.2 * np.sin(2 * np.pi * 1.5 * t)  # right hand: 20 cm amplitude at 1.5 Hz
        p[:, 3, 1] = 0.05 * (1 + np.sin(2 * np.pi * 1.0 * t))  # left foot lifts 5 cm at 1 Hz
        s = K.summarise(p, joints, fps)
        self.assertAlmostEqual(s["speed_mps"], 1.2, places=6)
        self.assertAlmostEqual(s["travel_m"], 1.2 * (T - 1) / fps, places=6)
        self.assertAlmostEqual(s["Hand_R_osc_cm"], 100 * 0.2 / np.sqrt(2), delta=0.5)  # std of a sine
        self.assertAlmostEqual(s["Hand_R_hz"], 1.5, delta=fps / T)
        self.assertLess(s["Hand_L_osc_cm"], 1e-9)
        self.assertAlmostEqual(s["Foot_L_lift_cm"], 100 * 0.05 / np.sqrt(2), delta=0.3)
        self.assertAlmostEqual(s["Foot_L_hz"], 1.0, delta=fps / T)
        self.assertLess(s["Foot_R_lift_cm"], 1e-9)
        self.assertAlmostEqual(s["straightness"], 1.0, places=6)
        # the 1.5 Hz wave survives the 0.75 Hz high-pass; a slow 0.2 Hz raise of the left hand does not
        self.assertAlmostEqual(s["Hand_R_fast_cm"], s["Hand_R_osc_cm"], delta=1.0)
        p[:, 1, 1] += 0.3 * np.sin(2 * np.pi * 0.2 * t)
        s = K.summarise(p, joints, fps)
        self.assertGreater(s["Hand_L_osc_cm"], 15.0)
        self.assertLess(s["Hand_L_fast_cm"], 0.2 * s["Hand_L_osc_cm"])


class WaveFastMotionTests(unittest.TestCase):
    """evaluate_vae.fast_motion: a 0.7 Hz wave on top of a slow raise keeps its size and frequency, the raise
    alone scores near 0."""

    def test_wave_over_raise(self):
        fps, t = 20.0, np.arange(160) / 20.0
        p = np.zeros((160, 3, 3))
        p[:, 0] = [0.0, 0.9, 0.0]                                   # root
        p[:, 2, 1] = 1.2 + 0.3 * np.minimum(t / 4.0, 1.0)           # a raise over 4 s
        raise_only, _ = V.fast_motion(p, 2, fps)
        p[:, 2, 0] = 0.1 * np.sin(2 * np.pi * 0.7 * t)              # a 10 cm wave
        size, hz = V.fast_motion(p, 2, fps)
        self.assertLess(raise_only, 0.02)
        self.assertAlmostEqual(size, 0.1 / np.sqrt(2), delta=0.015)
        self.assertAlmostEqual(hz, 0.7, delta=0.07)
