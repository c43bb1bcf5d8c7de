"""AITS of the PyTorch reference pipeline (tools/bpc_ref/pipeline.py Model: eager, float32, torch.no_grad,
batch 1) on an exported model directory: the same pipelines, weights and timing method as
benchmarks/bench_aits.cpp, to compare the C++ library against.

    PYTHONPATH=tools /usr/bin/python3 -m bpc_ref.bench_torch --paper build-bench/paper_model --shipped data/model \
        --threads 1,2 [--cpp bench_aits.out]

Each thread count runs in its own process with OMP_NUM_THREADS = OPENBLAS_NUM_THREADS = n and
torch.set_num_threads(n) (OpenBLAS reads its thread count at load). AITS = text embedding given -> normalised
features: sampling + VAE decode; the +control pipelines also time phase extraction of the reference motion, the
manifold and the phase encoder (as the C++ binary). Text encoding is not timed.

Component rows (as bench_aits's, LCM components, seeded inputs): denoiser (one denoiser_lcm call),
controlnet_denoiser (controlnet_lcm residuals + one denoiser call), vae_decoder (--frames frames) and
phase_extraction (five body-part PAEs + manifold).

Prints `TORCH <pipeline> <config> threads=<n> <ms> ms` per row; with --cpp (the output of bench_aits), every
`AITS ...` line of it again with `torch=<ms> ms ratio=<torch / C++>` appended (ratio > 1: C++ is faster).
"""
import argparse
import json
import os
import re
import subprocess
import sys
import time

PIPELINES = ["lcm1", "lcm1+control", "ddim50", "flow", "flow+control"]
COMPONENTS = ["denoiser", "controlnet_denoiser", "vae_decoder", "phase_extraction"]


def child(args):
    import numpy as np
    import torch

    from .phase import manifold
    from .pipeline import Model

    n = args.child_threads
    torch.set_num_threads(n)
    out = []
    for cname, d in (("paper", args.paper), ("shipped", args.shipped)):
        if not d or not os.path.exists(os.path.join(d, "model.json")):
            print("config %s: no model at %r: skipped" % (cname, d), file=sys.stderr)
            continue
        m = Model(d)
        meta = m.meta
        tdim = meta["components"]["text_encoder"]["config"]["text_dim"]
        frames = min(args.frames, meta["components"]["vae"]["config"]["max_frames"])
        g = torch.Generator().manual_seed(123)
        emb = torch.randn(tdim, generator=g) * 0.5
        with_b = m.extractor.cfg["with_offset"] if m.extractor is not None else False
        ref = m.generate(emb, frames, 99, "lcm", steps=1) if "lcm" in m.denoisers else None
        comp = component_inputs(m, emb, ref, frames, with_b)
        for pl in args.pipelines:
            if pl in COMPONENTS:
                run_once = component_run(m, pl, comp, ref, with_b)
                if run_once is None:
                    print("  %s %s: the model lacks a component: skipped" % (pl, cname), file=sys.stderr)
                    continue
                out.append(time_row(run_once, pl, cname, n, args.reps, args.warmup, True))
                continue
            control = pl.endswith("+control")
            sampler = {"lcm1": "lcm", "lcm1+control": "lcm", "ddim50": "ddim"}.get(pl, "flow")
            kind = {"ddim": "ddpm"}.get(sampler, sampler)
            steps = 1 if sampler == "lcm" else 50 if sampler == "ddim" else None
            if kind not in m.denoisers or (control and (kind not in m.controlnets or m.extractor is None)):
                print("  %s %s: the model lacks a component: skipped" % (pl, cname), file=sys.stderr)
                continue

            def run_once():
                with torch.no_grad():
                    phase = None
                    if control:
                        phase = manifold(m.extract_phase(ref), with_b)
                    return m.generate(emb, frames, 7, sampler, steps=steps, phase=phase)

            long_pl = sampler != "lcm"
            out.append(time_row(run_once, pl, cname, n, args.reps_long if long_pl else args.reps,
                                min(args.warmup, 1) if long_pl else args.warmup, False))
    print(json.dumps(out))


def time_row(run_once, pl, cname, n, reps, warmup, component):
    """Warm-up, then `reps` timed calls of run_once: the row dict (ms)."""
    import numpy as np

    for _ in range(warmup):
        run_once()
    ts = []
    for _ in range(reps):
        t0 = time.perf_counter()
        run_once()
        ts.append((time.perf_counter() - t0) * 1e3)
    a = np.array(ts)
    row = {"pipeline": pl, "config": cname, "threads": n, "mean": float(a.mean()), "component": component,
           "p50": float(np.percentile(a, 50)), "p90": float(np.percentile(a, 90)), "reps": reps}
    print("  torch %-19s %-7s threads=%d  mean %8.2f ms  p50 %8.2f  p90 %8.2f  (%d runs)"
          % (pl, cname, n, row["mean"], row["p50"], row["p90"], reps), file=sys.stderr, flush=True)
    return row


def component_inputs(m, emb, ref, frames, with_b):
    """Seeded inputs of the component rows: LCM's timestep and w, a latent, the reference's control embedding."""
    import torch

    from .phase import manifold

    n, ld = m.vae.tokens_for(frames), m.vae.cfg["latent_dim"]
    g = torch.Generator().manual_seed(5)
    c = {"z": torch.randn(1, n, ld, generator=g), "emb": emb[None], "frames": frames,
         "t": torch.tensor([float(m.meta["schedule"]["lcm_timesteps"]["1"][0])]),
         "w": torch.tensor([float(m.meta["sampling"]["lcm_guidance"])]),
         "strength": float(m.meta["sampling"]["control_strength"]), "control": None}
    if ref is not None and m.extractor is not None and "lcm" in m.controlnets:
        with torch.no_grad():
            ph = manifold(m.extract_phase(ref), with_b)[None]
            c["control"] = m.controlnets["lcm"].control_embedding(ph, torch.tensor([frames]))
    return c


def component_run(m, name, c, ref, with_b):
    """The timed call of component row `name` (None when the model lacks what it needs)."""
    import torch

    from .phase import manifold

    den, cn = m.denoisers.get("lcm"), m.controlnets.get("lcm")
    if name == "denoiser" and den is not None:
        return torch.no_grad()(lambda: den(c["z"], c["t"], c["emb"], guidance=c["w"]))
    if name == "controlnet_denoiser" and den is not None and cn is not None and c["control"] is not None:
        def run():
            res = cn(c["z"], c["t"], c["emb"], c["control"], guidance=c["w"], strength=c["strength"])
            return den(c["z"], c["t"], c["emb"], guidance=c["w"], residuals=res)
        return torch.no_grad()(run)
    if name == "vae_decoder":
        return torch.no_grad()(lambda: m.vae.decode(c["z"], c["frames"]))
    if name == "phase_extraction" and m.extractor is not None and ref is not None:
        return torch.no_grad()(lambda: manifold(m.extract_phase(ref), with_b))
    return None


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--paper", default="build-bench/paper_model")
    ap.add_argument("--shipped", default="data/model")
    ap.add_argument("--threads", default="1,2")
    ap.add_argument("--pipelines", default=",".join(PIPELINES + COMPONENTS))
    ap.add_argument("--reps", type=int, default=20)
    ap.add_argument("--reps-long", type=int, default=5)
    ap.add_argument("--warmup", type=int, default=3)
    ap.add_argument("--frames", type=int, default=196)
    ap.add_argument("--cpp", default=None, help="output of bench_aits to merge with")
    ap.add_argument("--json", default=None, help="write the torch rows here")
    ap.add_argument("--from-json", default=None, help="do not run: merge the torch rows of an earlier --json")
    ap.add_argument("--child-threads", type=int, default=0, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    args.pipelines = [p for p in args.pipelines.split(",") if p]
    if args.child_threads:
        return child(args)
    rows = json.load(open(args.from_json)) if args.from_json else []
    for n in [] if args.from_json else [int(t) for t in args.threads.split(",") if t]:
        env = dict(os.environ, OMP_NUM_THREADS=str(n), OPENBLAS_NUM_THREADS=str(n), MKL_NUM_THREADS=str(n))
        env["PYTHONPATH"] = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
        cmd = [sys.executable, "-m", "bpc_ref.bench_torch", "--child-threads", str(n), "--paper", args.paper,
               "--shipped", args.shipped, "--pipelines", ",".join(args.pipelines), "--reps", str(args.reps),
               "--reps-long", str(args.reps_long), "--warmup", str(args.warmup), "--frames", str(args.frames)]
        res = subprocess.run(cmd, env=env, stdout=subprocess.PIPE, check=True)
        rows += json.loads(res.stdout.decode().strip().splitlines()[-1])
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)
    for r in rows:
        print("TORCH %s %s threads=%d %.1f ms" % (r["pipeline"], r["config"], r["threads"], r["mean"]))
    if args.cpp:
        torch_ms = {(r["pipeline"], r["config"], r["threads"]): r["mean"] for r in rows}
        pat = re.compile(r"^AITS (\S+) (\S+) threads=(\d+) ([0-9.]+) ms")
        print("\n# C++ (bench_aits) vs PyTorch eager, same weights; ratio = torch / C++ (> 1: C++ is faster)")
        for line in open(args.cpp):
            mt = pat.match(line.strip())
            if not mt:
                continue
            key = (mt.group(1), mt.group(2), int(mt.group(3)))
            cpp = float(mt.group(4))
            if key in torch_ms:
                print("%s torch=%.1f ms ratio=%.2f" % (line.strip(), torch_ms[key], torch_ms[key] / cpp))
            else:
                print("%s torch=n/a" % line.strip())


if __name__ == "__main__":
    main()
