"""Golden file for the SHIPPED model (data/model): pipeline.py in float64 on the trained weights, small inputs.
tests/test_shipped.cpp checks that the C++ library reproduces it.

    PYTHONPATH=tools /usr/bin/python3 -m bpc_ref.golden_shipped [--model data/model] [--out data/golden/shipped.npz]

Contents: text embeddings; LCM 1 step, DDIM 10 steps (CFG), flow (default steps, CFG), 12 frames, seed 7;
the edit round trip on LCM: generate 24 frames -> extract_phase -> edits -> manifold -> generate with control.
Regenerate whenever data/model changes (the test also checks that model.json's checksums match the ones
recorded here, so a stale golden file fails loudly instead of comparing against the wrong weights).
"""
import argparse
import json
import os

import numpy as np
import torch

from .golden_e2e import params_arrays
from .golden import f64
from .phase import apply_edits, manifold, parse_edit
from .pipeline import Model

ROOT = os.path.join(os.path.dirname(__file__), "..", "..")
TEXTS = ["a person waves with the right hand", "a person walks forward"]
EDITS = ["right_arm.A*=1.5", "legs.F*=0.5", "right_arm.S+=0.125"]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", default=os.path.join(ROOT, "data", "model"))
    ap.add_argument("--out", default=os.path.join(ROOT, "data", "golden", "shipped.npz"))
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    m = Model(args.model, double=True)
    out = {"out.emb.%d" % i: f64(m.embed(t)) for i, t in enumerate(TEXTS)}
    emb = m.embed(TEXTS[0])
    out["out.lcm1"] = f64(m.generate(emb, 12, 7, "lcm", steps=1))
    out["out.ddim10"] = f64(m.generate(emb, 12, 7, "ddim", steps=10))
    out["out.flow"] = f64(m.generate(emb, 12, 7, "flow"))
    x = m.generate(emb, 24, 11, "lcm", steps=1)
    p = m.extract_phase(x)
    p2 = apply_edits(p, [parse_edit(e) for e in EDITS])
    man = manifold(p2)
    out["out.x"] = f64(x)
    out.update(params_arrays("", p))
    out["out.manifold"] = f64(man)
    out["out.x2"] = f64(m.generate(emb, 24, 11, "lcm", steps=1, phase=man))
    meta = json.load(open(os.path.join(args.model, "model.json")))
    sums = "\n".join("%s %s" % (k, v["sha256"]) for k, v in sorted(meta["components"].items()))
    out["in.checksums"] = np.frombuffer(sums.encode(), dtype=np.uint8).astype(np.int64)
    out["in.edits"] = np.frombuffer("\n".join(EDITS).encode(), dtype=np.uint8).astype(np.int64)
    np.savez_compressed(args.out, **out)
    print("wrote %s (%.1f KB)" % (args.out, os.path.getsize(args.out) / 1e3))


if __name__ == "__main__":
    main()
