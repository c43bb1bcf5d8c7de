"""Tests of the figure helpers (bpc_ref.render): they write a PNG and name a bad joint."""
import os
import sys
import tempfile
import unittest

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "tools"))

from bpc_ref import render  # noqa: E402


class RenderTests(unittest.TestCase):
    def setUp(self):
        self.names = ["Hips", "Hand_L", "Hand_R"]
        self.parents = [-1, 0, 0]
        t = np.arange(40) / 20.0
        self.P = np.zeros((40, 3, 3))
        self.P[:, 0, 1] = 1.0
        self.P[:, 1] = self.P[:, 0] + [0.3, 0.2, 0.0]
        self.P[:, 2] = self.P[:, 0] + [-0.3, 0.5, 0.0]
        self.P[:, 2, 0] += 0.1 * np.sin(2 * np.pi * 1.5 * t)

    def test_strip_and_traces_write_png(self):
        with tempfile.TemporaryDirectory() as d:
            for name, fn in (("strip.png", lambda p: render.render_strip(self.P, self.parents, p, names=self.names)),
                             ("trace.png", lambda p: render.render_traces(self.P, self.names, ["Hand_R"], p, 20.0))):
                path = os.path.join(d, name)
                fn(path)
                with open(path, "rb") as f:
                    self.assertEqual(f.read(8), b"\x89PNG\r\n\x1a\n")

    def test_unknown_joint_is_named(self):
        with tempfile.TemporaryDirectory() as d:
            with self.assertRaisesRegex(ValueError, "unknown joint 'Hand_X'"):
                render.render_traces(self.P, self.names, ["Hand_X"], os.path.join(d, "x.png"), 20.0)


if __name__ == "__main__":
    unittest.main()
