"""A flow backbone larger than the DDPM / LCM pair (`flow_denoiser` in the training config): the override reaches
the flow backbone and its Phase ControlNet and nothing else, and a ControlNet only starts from a backbone of its
own size."""
import copy
import json
import os
import unittest

import torch

from bpc_ref import train as T
from bpc_ref.models import Denoiser, PhaseControlNet

ROOT = os.path.join(os.path.dirname(__file__), "..", "..")
SHIPPED = os.path.join(ROOT, "tools", "bpc_ref", "configs", "shipped.json")


def tiny_config():
    """shipped.json shrunk to a few small layers, with a flow backbone twice as wide as the others."""
    with open(SHIPPED) as f:
        cfg = json.load(f)
    cfg["vae"].update(n_latent=6, latent_dim=4)
    cfg["denoiser"].update(d_model=16, ff_size=32, n_layers=3, time_dim=16, n_heads=2)
    cfg["flow_denoiser"] = {"d_model": 32, "ff_size": 64, "time_dim": 32}
    return cfg


class BackboneSizeTests(unittest.TestCase):
    def test_override_reaches_only_the_flow_backbone(self):
        cfg = tiny_config()
        self.assertEqual(T.denoiser_cfg(cfg, backbone="flow")["d_model"], 32)
        self.assertEqual(T.denoiser_cfg(cfg, backbone="flow")["n_layers"], 3)  # not overridden: shared
        self.assertEqual(T.denoiser_cfg(cfg)["d_model"], 16)
        self.assertEqual(T.denoiser_cfg(cfg, cfg["lcm"]["guidance_dim"], "lcm")["d_model"], 16)
        self.assertEqual(T.controlnet_cfg(cfg, "flow")["denoiser"]["d_model"], 32)
        self.assertEqual(T.controlnet_cfg(cfg, "flow")["denoiser"]["guidance_dim"], 0)
        self.assertEqual(T.controlnet_cfg(cfg, "lcm")["denoiser"]["d_model"], 16)
        self.assertEqual(T.controlnet_cfg(cfg, "lcm")["denoiser"]["guidance_dim"], cfg["lcm"]["guidance_dim"])

    def test_without_override_all_backbones_share_the_sizes(self):
        cfg = tiny_config()
        del cfg["flow_denoiser"]
        self.assertEqual(T.denoiser_cfg(cfg, backbone="flow"), T.denoiser_cfg(cfg, backbone="ddpm"))

    def test_unknown_backbone_is_refused(self):
        with self.assertRaises(ValueError) as e:
            T.denoiser_cfg(tiny_config(), backbone="flwo")
        self.assertIn("flwo", str(e.exception))

    def test_controlnet_starts_from_a_backbone_of_its_size_only(self):
        cfg = tiny_config()
        flow = Denoiser(T.denoiser_cfg(cfg, backbone="flow"))
        cn = PhaseControlNet(T.controlnet_cfg(cfg, "flow"))
        cn.init_from_backbone(flow)
        for k, v in cn.controlnet.state_dict().items():
            self.assertTrue(torch.equal(v, flow.state_dict()[k]), k)
        small = copy.deepcopy(cfg)
        del small["flow_denoiser"]
        with self.assertRaises(RuntimeError):  # size mismatch: the d 16 DDPM trunk into a d 32 ControlNet
            cn.init_from_backbone(Denoiser(T.denoiser_cfg(small, backbone="ddpm")))


if __name__ == "__main__":
    unittest.main()
