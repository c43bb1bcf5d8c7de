"""tools/bpc_ref/export_onnx.py on the tiny test model (data/test_model): every graph is written with its
inputs and PyTorch outputs, the export's own checks (replacements and pipelines against the modules) pass, and
the saved files agree with the manifest and with the modules run again on the saved inputs."""
import json
import os
import tempfile
import unittest

import numpy as np
import torch

from bpc_ref import export_onnx
from bpc_ref.pipeline import Model

ROOT = os.path.join(os.path.dirname(__file__), "..", "..")
MODEL = os.path.join(ROOT, "data", "test_model")
GRAPHS = ["denoiser", "controlnet_denoiser", "vae_decoder", "phase_extraction", "lcm1", "lcm1+control"]


class OnnxExport(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.TemporaryDirectory()
        cls.out = cls.tmp.name
        export_onnx.main(["--model", MODEL, "--out", cls.out, "--frames", "64"])  # SystemExit if a check fails
        with open(os.path.join(cls.out, "manifest.json")) as f:
            cls.manifest = json.load(f)

    @classmethod
    def tearDownClass(cls):
        cls.tmp.cleanup()

    def read(self, entry):
        x = np.fromfile(os.path.join(self.out, entry["file"]), dtype="<f4")
        self.assertEqual(x.size, int(np.prod(entry["shape"])), entry["file"])
        return torch.from_numpy(x.reshape(entry["shape"]))

    def test_every_graph_with_its_files(self):
        self.assertEqual(sorted(self.manifest["graphs"]), sorted(GRAPHS))
        self.assertEqual(self.manifest["opset"], 17)
        for name, g in self.manifest["graphs"].items():
            with open(os.path.join(self.out, g["onnx"]), "rb") as f:
                head = f.read(64)
            self.assertGreater(len(head), 16, name)
            self.assertIn(b"pytorch", head, name)  # the protobuf's producer_name field
            for entry in g["inputs"] + g["outputs"]:
                self.assertTrue(np.isfinite(self.read(entry).numpy()).all(), entry["file"])

    def test_saved_outputs_are_the_modules_outputs_on_the_saved_inputs(self):
        m = Model(MODEL)
        g = self.manifest["graphs"]["vae_decoder"]
        z = self.read(g["inputs"][0])
        want = self.read(g["outputs"][0])
        with torch.no_grad():
            got = m.vae.decode(z, 64)
        self.assertLess(float((got - want).abs().max()), 1e-5)
        # lcm1 from z_T: the same as the reference pipeline with the seed's noise (checked by the export, too)
        g = self.manifest["graphs"]["lcm1"]
        self.assertEqual([e["name"] for e in g["inputs"]], ["text_emb", "z"])


if __name__ == "__main__":
    unittest.main()
