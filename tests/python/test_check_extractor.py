"""bpc_ref.check_extractor's protocols: the clip sets (any clip / clips that move the part) and the table's medians
(NaN entries, e.g. a phase advance of a part that does not move, are left out of a median, not propagated)."""
import os
import sys
import unittest

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "tools"))

from bpc_ref import check_extractor as CE  # noqa: E402
from bpc_ref.phase import PARTS  # noqa: E402
from bpc_ref.results import FIG_CONTENTS  # noqa: E402


class FakeData:
    def __init__(self):
        contents = ["walk", "wave-right-hand", "bow", "wave-left-hand", "run"] * 8
        self.clips = [{"content": c} for c in contents]
        self.lengths = [30 if i % 7 == 0 else 80 for i in range(len(contents))]

    def __len__(self):
        return len(self.clips)


class ClipSetTests(unittest.TestCase):
    def test_moving_clips_move_the_part_and_are_long_enough(self):
        data = FakeData()
        sets = CE.clip_sets(data, 5)
        for p in PARTS:
            self.assertEqual(len(sets["any"][p]), 5)
            self.assertEqual(sets["any"][p], sets["any"]["trunk"])   # the same clips for every part
            self.assertTrue(sets["moving"][p])
            for i in sets["moving"][p]:
                self.assertIn(data.clips[i]["content"], FIG_CONTENTS[p])
                self.assertGreaterEqual(data.lengths[i], 48)
        self.assertNotIn("walk", {data.clips[i]["content"] for i in sets["moving"]["right_up"]})


class TableTests(unittest.TestCase):
    def test_median_skips_nan(self):
        rows = {(p, k, v): [(0.5, 1.0, float("nan"), 0.0, 0.6), (0.7, 1.0, 2.0, 0.2, float("nan")),
                            (0.6, 1.0, 4.0, 0.1, 0.8)] for p in PARTS for k, v in CE.COMMANDS}
        text = CE.table(rows)
        line = [l for l in text.splitlines() if l.startswith("| left_up | A x 0.5")][0]
        cells = [c.strip() for c in line.strip("|").split("|")]
        self.assertEqual(cells[2:], ["3", "0.60", "1.00", "3.00", "0.10", "0.70"])
        rows[("trunk", "F", 1.5)] = [(1.0, 1.0, float("nan"), 0.0, float("nan"))]
        self.assertTrue(CE.table(rows).splitlines()[-1].endswith("| - | 0.00 | - |"))


if __name__ == "__main__":
    unittest.main()
