"""realism.long_summary: the ratio long / single window of the medians per measure, over label x sampler rows,
with the locomotion rows apart."""
import os
import sys
import unittest

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "tools"))

from bpc_ref.realism import COLS, long_summary  # noqa: E402


def rows(scale, n=3):
    return [{k: scale * (1.0 + 0.01 * i) for k, _, _ in COLS} for i in range(n)]


class LongSummaryTests(unittest.TestCase):
    def test_ratios(self):
        report = {"walk": {"flow": {"single": rows(1.0), "pieces": [rows(0.5), rows(0.5)]}},
                  "wave-right-hand": {"flow": {"single": rows(1.0), "pieces": [rows(1.0)]},
                                      "lcm": {"single": rows(2.0), "pieces": [rows(2.0)]}}}
        lines = long_summary(report)
        speed = next(l for l in lines if l.startswith("| speed m/s |"))
        # ratios 0.5 (walk), 1.0, 1.0: median 1.00, range 0.50-1.00, 2 of 3 within 0.8-1.25; locomotion: the walk only
        self.assertEqual(speed, "| speed m/s | 1.00 | 0.50-1.00 | 2 / 3 | 0.50, 0.50-0.50 |")
        self.assertEqual(sum(l.startswith("| ") and "/" in l for l in lines[4:]), len(COLS))

    def test_motionless_measure_is_left_out(self):
        single = rows(1.0)
        for r in single:
            r["speed"] = 0.0
        lines = long_summary({"bow": {"ddim": {"single": single, "pieces": [rows(1.0)]}}})
        self.assertFalse(any(l.startswith("| speed m/s |") for l in lines))
        self.assertTrue(any(l.startswith("| foot Hz | 1.00 |") for l in lines))

    def test_values_that_show_as_zero_are_left_out(self):
        # a standing motion's skating: 0.003 cm/s in the single windows shows as "0"; 100 cm/s in the pieces
        # would read as a ratio of 33,000
        single, pieces = rows(1.0), rows(1.0)
        for r in single:
            r["skate"] = 0.003
        for r in pieces:
            r["skate"] = 100.0
        lines = long_summary({"bow": {"flow": {"single": single, "pieces": [pieces]}}})
        self.assertFalse(any(l.startswith("| skate cm/s |") for l in lines))
        single[1]["skate"] = single[2]["skate"] = 2.0  # median 2 cm/s: shown, so a ratio
        lines = long_summary({"bow": {"flow": {"single": single, "pieces": [pieces]}}})
        self.assertTrue(any(l.startswith("| skate cm/s | 50.00 |") for l in lines))


if __name__ == "__main__":
    unittest.main()
