"""Merged table of the peer benchmark (scripts/bench_aits.sh, docs/performance.md): bpc (bench_aits) vs
PyTorch eager (bench_torch.py) vs ONNX Runtime (scripts/ort/bench_ort.mjs) on the same weights, per pipeline
and component row and thread count, and the largest output differences between the three on the exported
inputs (tools/bpc_ref/export_onnx.py).

    PYTHONPATH=tools /usr/bin/python3 -m bpc_ref.bench_peers --cpp build-bench/bench_aits.out \
        --torch build-bench/bench_torch.json --ort build-bench/bench_ort.json --onnx build-bench/onnx

One line per row (ratio = peer / bpc: > 1 means bpc is faster; n/a where a peer has no such row):
    ROW <row> <config> threads=<n> bpc=<ms> torch=<ms> ort=<ms> torch/bpc=<x> ort/bpc=<x>
then per exported output:
    DIFF <graph> <output> bpc-torch=<d> ort-torch=<d> ort-bpc=<d> max|torch|=<x>
Any input file may be missing (that peer's columns read n/a).
"""
import argparse
import json
import os
import re

import numpy as np

ROW = re.compile(r"^(AITS|COMPONENT) (\S+) (\S+) threads=(\d+) ([0-9.]+) ms")


def read_cpp(path):
    """(row, config, threads) -> (ms, component), and bench_aits's PEAK / SGEMM lines."""
    rows, rates = {}, []
    if path and os.path.exists(path):
        for line in open(path):
            if line.startswith(("PEAK ", "SGEMM ")):
                rates.append(line.rstrip())
            mt = ROW.match(line.strip())
            if mt:
                rows[(mt.group(2), mt.group(3), int(mt.group(4)))] = (float(mt.group(5)), mt.group(1) == "COMPONENT")
    return rows, rates


def read_json(path):
    if path and os.path.exists(path):
        with open(path) as f:
            return json.load(f)
    return None


def bpc_torch_diffs(onnx_dir):
    """(graph, output) -> max |bpc - torch| from <graph>.<output>.bin and .bpc.bin (None when bpc's is missing)."""
    out = {}
    man = read_json(os.path.join(onnx_dir, "manifest.json")) if onnx_dir else None
    if not man:
        return out, {}
    scale = {}
    for g, e in man["graphs"].items():
        for o in e["outputs"]:
            ref = np.fromfile(os.path.join(onnx_dir, o["file"]), dtype="<f4")
            scale[(g, o["name"])] = float(np.abs(ref).max())
            bp = os.path.join(onnx_dir, o["file"][:-4] + ".bpc.bin")
            out[(g, o["name"])] = float(np.abs(np.fromfile(bp, dtype="<f4") - ref).max()) if os.path.exists(bp) else None
    return out, scale


def fmt_ms(x):
    return "n/a" if x is None else "%.2f" % x


def fmt_d(x):
    return "n/a" if x is None else "%.3g" % x


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cpp", default="build-bench/bench_aits.out")
    ap.add_argument("--torch", default="build-bench/bench_torch.json")
    ap.add_argument("--ort", default="build-bench/bench_ort.json")
    ap.add_argument("--onnx", default="build-bench/onnx")
    ap.add_argument("--notes", default=None, help="text printed first (bench_aits.sh: the load and CPU stamps)")
    args = ap.parse_args(argv)
    cpp, rates = read_cpp(args.cpp)
    if args.notes and os.path.exists(args.notes):
        print("\n# conditions\n" + open(args.notes).read().rstrip())
    for line in rates:
        print(line)
    torch_rows = {(r["pipeline"], r["config"], r["threads"]): r["mean"] for r in read_json(args.torch) or []}
    ort = read_json(args.ort) or {"rows": [], "diffs": []}
    # The ONNX graphs are exported from the paper model.
    ort_rows = {(r["graph"], "paper", r["threads"]): r["mean"] for r in ort["rows"]}

    keys = list(cpp)
    for k in list(torch_rows) + list(ort_rows):
        if k not in cpp and k not in keys:
            keys.append(k)
    print("\n# bpc vs PyTorch eager vs ONNX Runtime, same weights; ratio = peer / bpc (> 1: bpc is faster)")
    print("| row | config | threads | bpc ms | torch ms | ort ms | torch/bpc | ort/bpc |")
    print("|---|---|---|---|---|---|---|---|")
    lines = []
    for k in keys:
        b = cpp.get(k, (None, False))[0]
        t, o = torch_rows.get(k), ort_rows.get(k)
        rt = "%.2f" % (t / b) if b and t else "n/a"
        ro = "%.2f" % (o / b) if b and o else "n/a"
        print("| %s | %s | %d | %s | %s | %s | %s | %s |" % (k[0], k[1], k[2], fmt_ms(b), fmt_ms(t), fmt_ms(o), rt, ro))
        lines.append("ROW %s %s threads=%d bpc=%s torch=%s ort=%s torch/bpc=%s ort/bpc=%s"
                     % (k[0], k[1], k[2], fmt_ms(b), fmt_ms(t), fmt_ms(o), rt, ro))
    print()
    for line in lines:
        print(line)

    bt, scale = bpc_torch_diffs(args.onnx)
    od = {(d["graph"], d["output"]): d for d in ort["diffs"]}
    if bt or od:
        print("\n# largest |difference| of the outputs on the exported inputs (%s)" % args.onnx)
        for key in list(bt) + [k for k in od if k not in bt]:
            d = od.get(key, {})
            print("DIFF %s %s bpc-torch=%s ort-torch=%s ort-bpc=%s max|torch|=%s"
                  % (key[0], key[1], fmt_d(bt.get(key)), fmt_d(d.get("ort_torch")), fmt_d(d.get("ort_bpc")),
                     fmt_d(scale.get(key, d.get("max_torch")))))


if __name__ == "__main__":
    main()
