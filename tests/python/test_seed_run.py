"""bpc_ref.seed_run: a run folder seeded from an exported model (the fallback on a machine without checkpoints)
holds exactly the exported weights, refuses a config that differs, and a seeded stage can be fine-tuned further
(no optimiser state in the checkpoint)."""
import json
import os
import tempfile
import types
import unittest

import numpy as np
import torch

from bpc_ref import seed_run
from bpc_ref import train as T
from bpc_ref.models import Denoiser, MotionVAE

ROOT = os.path.join(os.path.dirname(__file__), "..", "..")
MODEL = os.path.join(ROOT, "data", "test_model")


def write_json(obj, path):
    with open(path, "w") as f:
        json.dump(obj, f)


def training_config():
    """The training config whose components are those of data/test_model."""
    with open(os.path.join(MODEL, "model.json")) as f:
        comps = json.load(f)["components"]
    den = {k: v for k, v in comps["denoiser_ddpm"]["config"].items()
           if k not in ("n_latent", "latent_dim", "text_dim", "guidance_dim")}
    pe = comps["controlnet_lcm"]["config"]["phase_encoder"]
    with_offset = comps["phase_extractor"]["config"]["with_offset"]
    return {"vae": comps["vae"]["config"], "denoiser": den,
            "text_encoder": {"text_dim": comps["text_encoder"]["config"]["text_dim"]},
            "lcm": {"guidance_dim": comps["denoiser_lcm"]["config"]["guidance_dim"]},
            "controlnet": {"cond_hidden": comps["controlnet_lcm"]["config"]["cond_hidden"],
                           "phase_channels": pe["channels"], "kernel": pe["kernel"]},
            "phase": {"channels": pe["phase_dim"] // (5 * (3 if with_offset else 2)), "with_offset": with_offset}}


def seed(run, config_path, stages):
    seed_run.seed(types.SimpleNamespace(config=config_path, model=MODEL, run=run, stages=stages))


class SeedRunTests(unittest.TestCase):
    def setUp(self):
        self.tmp = tempfile.TemporaryDirectory()
        self.run = os.path.join(self.tmp.name, "run")
        self.cfg = training_config()
        self.cfg_path = os.path.join(self.tmp.name, "config.json")
        write_json(self.cfg, self.cfg_path)

    def tearDown(self):
        self.tmp.cleanup()

    def test_seeded_weights_are_the_exported_ones(self):
        seed(self.run, self.cfg_path, ["vae", "denoiser", "flow", "lcm"])
        vae_npz = np.load(os.path.join(MODEL, "vae.npz"))
        ck = torch.load(os.path.join(self.run, "vae.pt"))
        self.assertTrue(ck["final"])
        vae = MotionVAE(self.cfg["vae"])
        vae.load_state_dict(ck["modules"]["vae"])  # strict: every parameter, nothing else
        np.testing.assert_array_equal(ck["latent_std"].numpy(), vae_npz["latent_std"])
        np.testing.assert_array_equal(vae.state_dict()["mem_pos"].numpy(), vae_npz["mem_pos"])
        for stage, key, npz, gd, kind in (("denoiser", "denoiser", "denoiser_ddpm", 0, "ddpm"),
                                          ("flow", "flow", "denoiser_flow", 0, "flow"),
                                          ("lcm", "ema", "denoiser_lcm", self.cfg["lcm"]["guidance_dim"], "lcm")):
            ck = torch.load(os.path.join(self.run, stage + ".pt"))
            d = Denoiser(T.denoiser_cfg(self.cfg, gd, kind))
            d.load_state_dict(ck["modules"][key])
            arrays = np.load(os.path.join(MODEL, npz + ".npz"))
            for name, t in d.state_dict().items():
                np.testing.assert_array_equal(t.numpy(), arrays[name], err_msg="%s %s" % (stage, name))
        self.assertIn("student", torch.load(os.path.join(self.run, "lcm.pt"))["modules"])

    def test_seeded_controlnets_are_the_exported_ones(self):
        from bpc_ref.models import PhaseControlNet
        seed(self.run, self.cfg_path, ["control-lcm", "control-flow"])
        for stage, npz, kind in (("control-lcm", "controlnet_lcm", "lcm"), ("control-flow", "controlnet_flow", "flow")):
            ck = torch.load(os.path.join(self.run, stage + ".pt"))
            self.assertTrue(ck["final"])
            cn = PhaseControlNet(T.controlnet_cfg(self.cfg, kind))
            cn.load_state_dict(ck["modules"]["controlnet"])  # strict
            arrays = np.load(os.path.join(MODEL, npz + ".npz"))
            for name, t in cn.state_dict().items():
                np.testing.assert_array_equal(t.numpy(), arrays[name], err_msg="%s %s" % (stage, name))

    def test_differing_config_is_refused(self):
        self.cfg["vae"]["latent_dim"] = 4
        write_json(self.cfg, self.cfg_path)
        with self.assertRaises(SystemExit) as e:
            seed(self.run, self.cfg_path, ["vae"])
        self.assertIn("latent_dim", str(e.exception))
        self.assertFalse(os.path.exists(os.path.join(self.run, "vae.pt")))

    def test_existing_checkpoint_is_left_alone(self):
        os.makedirs(self.run)
        path = os.path.join(self.run, "flow.pt")
        torch.save({"marker": 1}, path)
        seed(self.run, self.cfg_path, ["flow"])
        self.assertEqual(torch.load(path), {"marker": 1})

    def test_seeded_stage_resumes_with_a_fresh_optimiser(self):
        seed(self.run, self.cfg_path, ["flow"])
        flow = Denoiser(T.denoiser_cfg(self.cfg, backbone="flow"))
        opt = torch.optim.AdamW(flow.parameters(), 1e-4)
        args = types.SimpleNamespace(run=self.run, max_minutes=None)
        st = T.Stage(args, "flow", {"flow": flow}, opt, 10)
        self.assertEqual(st.step, 0)
        arrays = np.load(os.path.join(MODEL, "denoiser_flow.npz"))
        np.testing.assert_array_equal(flow.state_dict()["query_pos"].numpy(), arrays["query_pos"])


if __name__ == "__main__":
    unittest.main()
