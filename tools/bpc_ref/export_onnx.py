"""ONNX export of a bpc model directory (docs/onnx.md): the components and the LCM pipelines as ONNX graphs
(opset 17, batch 1, fixed shapes), for ONNX Runtime, Unity Sentis and other engines, and for the peer benchmark
(scripts/bench_aits.sh: bench_aits vs PyTorch vs ONNX Runtime on the same weights).

    PYTHONPATH=tools /usr/bin/python3 -m bpc_ref.export_onnx --model build-bench/paper_model --out build-bench/onnx

Graphs (inputs -> outputs; T = --frames, n x l = the latent, D = features, P = the phase manifold width):
  denoiser             z [1, n, l], timestep [1], text_emb [1, text_dim], guidance [1] -> eps [1, n, l]
                       (one denoiser_lcm call; guidance = LCM's embedded w)
  controlnet_denoiser  the same + control [1, n, l] (the control embedding) -> eps: controlnet_lcm's residuals
                       + one denoiser_lcm call with them
  vae_decoder          z [1, n, l] (un-normalised) -> features [1, T, D]
  phase_extraction     features [1, T, D] (normalised) -> manifold [1, T, P], A, F, B [1, T, 5, K]: the five
                       body-part PAE encoders over the window centred on every frame + FFT parameters (S is
                       left out: ONNX has no atan2; the manifold takes cos / sin of the shift directly)
  lcm1                 text_emb, z_T [1, n, l] -> features [1, T, D]: 1 LCM step (t = lcm_timesteps["1"],
                       w = lcm_guidance), latent un-normalisation, VAE decode (the saved z_T is
                       bpc_ref.rng.Rng(--seed)'s, as bpc's C++ draws it)
  lcm1+control         text_emb, z_T, ref_features [1, T, D] -> features: phase_extraction + manifold + phase
                       encoder / control MLP + ControlNet + denoiser + un-normalisation + decode

Every graph is traced from bpc_ref's own modules (models.py, phase.py). Two operations the exporter cannot
take are replaced by exact equivalents, each checked here against the module (max abs diff printed):
torch.fft.rfft in the PAE parameters (a DFT as two matrix products with cos / sin tables, what bpc's C++ does)
and adaptive_avg_pool1d in the phase encoder (196 -> 16 bins does not divide: a fixed [T, n] averaging
matrix).

Per graph, --out gets <graph>.onnx, the seeded input(s) and PyTorch's output(s) as raw little-endian float32
(<graph>.<tensor>.bin) and manifest.json listing names, shapes and files (read by scripts/ort/bench_ort.mjs and
`bench_aits --io DIR`, which writes bpc's outputs for the same inputs as <graph>.<tensor>.bpc.bin).
"""
import argparse
import json
import math
import os

import numpy as np
import torch
import torch.nn.functional as F

from .phase import PARTS
from .pipeline import Model
from .rng import Rng
from .schedule import lcm_boundary

OPSET = 17


# ---- export-friendly, numerically equivalent pieces ------------------------------------------------------------
def pae_parameters(pae, lat):
    """models.PeriodicAutoencoder.parameters_of with the rfft as matrix products (bins 0..N/2, exact DFT).
    Returns A, F, (cos 2 pi S, sin 2 pi S), B: ONNX has no atan2, and the manifold only needs the shift's cosine
    and sine, which are v / |v| for S = atan2(v1, v0) / 2 pi (atan2(0, 0) = 0: cos 1, sin 0)."""
    n = lat.shape[-1]
    j = torch.arange(n, dtype=torch.float64)
    m = torch.arange(n // 2 + 1, dtype=torch.float64)
    ang = 2 * math.pi * torch.remainder(m[:, None] * j[None], n) / n  # reduced mod n as bpc's tables
    cos, sin = torch.cos(ang).t().to(lat.dtype), torch.sin(ang).t().to(lat.dtype)  # [N, bins]
    re, im = lat @ cos, -(lat @ sin)
    power = re[..., 1:] ** 2 + im[..., 1:] ** 2
    total = power.sum(-1)
    freq = (pae.freqs.to(lat.dtype) * power).sum(-1) / total.clamp(min=1e-12)
    amp = 2.0 * torch.sqrt(total) / n
    offset = re[..., 0] / n
    v = torch.stack([fc(lat[:, i]) for i, fc in enumerate(pae.phase_fc)], dim=1)
    r = torch.sqrt(v[..., 0] ** 2 + v[..., 1] ** 2)
    safe = torch.where(r > 0, r, torch.ones_like(r))
    cos_s = torch.where(r > 0, v[..., 0] / safe, torch.ones_like(r))
    sin_s = torch.where(r > 0, v[..., 1] / safe, torch.zeros_like(r))
    return amp, freq, (cos_s, sin_s), offset


def pooling_matrix(t, n, dtype):
    """[n, t]: row i averages frames [floor(i t / n), ceil((i + 1) t / n)) (torch's adaptive_avg_pool1d)."""
    p = torch.zeros(n, t, dtype=torch.float64)
    for i in range(n):
        a, b = (i * t) // n, -(-((i + 1) * t) // n)
        p[i, a:b] = 1.0 / (b - a)
    return p.to(dtype)


class PhaseExtraction(torch.nn.Module):
    """phase.PhaseExtractor.extract (frame stride 1) + phase.manifold, batch 1."""

    def __init__(self, extractor):
        super().__init__()
        self.ex = extractor
        self.with_offset = extractor.cfg["with_offset"]

    def params(self, feats):
        n = self.ex.cfg["pae"]["window"]
        half = n // 2
        out = {"A": [], "F": [], "cos": [], "sin": [], "B": []}
        for p in PARTS:
            v = self.ex.part_input(feats, p)[0]  # [T, C]
            t, c = v.shape
            padded = torch.cat([v[:1].expand(half, -1), v, v[-1:].expand(half, -1)], dim=0)
            # the T centred windows [T, C, n] as one gather (unfold, which models.centred_windows uses, exports
            # as a loop of slices)
            idx = torch.arange(t)[:, None] + torch.arange(n)[None]
            win = padded[idx].permute(0, 2, 1)
            pae = self.ex.parts[p]
            a, f, (cs, sn), b = pae_parameters(pae, pae.latent(win))
            for key, val in zip(("A", "F", "cos", "sin", "B"), (a, f, cs, sn, b)):
                out[key].append(val[None])  # [1, T, K]
        return {k: torch.stack(v, dim=2) for k, v in out.items()}  # [1, T, 5, K]

    def manifold(self, prm):
        m = torch.stack([prm["A"] * prm["cos"], prm["A"] * prm["sin"]], dim=-1).flatten(-3)
        if self.with_offset:
            m = torch.cat([m, prm["B"].flatten(-2)], dim=-1)
        return m

    def forward(self, feats):
        prm = self.params(feats)
        return self.manifold(prm), prm["A"], prm["F"], prm["B"]


def control_embedding(cn, phase):
    """models.PhaseControlNet.control_embedding at batch 1, full length, pooling as a matrix product."""
    pe = cn.phase_encoder
    t = phase.shape[1]
    h = phase.transpose(1, 2)
    for conv in pe.convs:
        h = F.silu(conv(h))
    pool = pooling_matrix(t, pe.tokens_for(t), phase.dtype)
    g = pe.proj(torch.matmul(h, pool.t()).transpose(1, 2))  # [1, n, latent_dim]
    return cn.cond_mlp_3(F.silu(cn.cond_mlp_2(F.silu(cn.cond_mlp_1(g)))))


class DenoiserCall(torch.nn.Module):
    def __init__(self, den):
        super().__init__()
        self.den = den

    def forward(self, z, timestep, text_emb, guidance):
        return self.den(z, timestep, text_emb, guidance=guidance)


class ControlNetDenoiserCall(torch.nn.Module):
    def __init__(self, cn, den, strength):
        super().__init__()
        self.cn, self.den, self.strength = cn, den, strength

    def forward(self, z, timestep, text_emb, guidance, control):
        res = self.cn(z, timestep, text_emb, control, guidance=guidance, strength=self.strength)
        return self.den(z, timestep, text_emb, guidance=guidance, residuals=res)


class VaeDecode(torch.nn.Module):
    def __init__(self, vae, frames):
        super().__init__()
        self.vae, self.frames = vae, frames

    def forward(self, z):
        return self.vae.decode(z, self.frames)


class Lcm1(torch.nn.Module):
    """pipeline.Model.generate(sampler="lcm", steps=1) from z_T, [+ control from a reference motion]."""

    def __init__(self, m, frames, control):
        super().__init__()
        s, sch = m.meta["sampling"], m.meta["schedule"]
        self.m, self.frames = m, frames
        self.den = m.denoisers["lcm"]
        self.vae = m.vae
        self.t = sch["lcm_timesteps"]["1"][0]
        self.w = float(s["lcm_guidance"])
        self.strength = float(s["control_strength"])
        a = m.schedule.abar(self.t).item()
        self.sa, self.s1a = math.sqrt(a), math.sqrt(1 - a)
        self.c_skip, self.c_out = lcm_boundary(self.t)
        n = m.vae.tokens_for(frames)
        self.register_buffer("lat_mean", m.latent_mean[:n].clone())
        self.register_buffer("lat_std", m.latent_std[:n].clone())
        if control:
            self.cn = m.controlnets["lcm"]
            self.phase = PhaseExtraction(m.extractor)
        else:
            self.cn = None

    def forward(self, text_emb, z, ref_features=None):
        tt = torch.full((1,), float(self.t))
        wt = torch.full((1,), self.w)
        res = None
        if self.cn is not None:
            manifold = self.phase(ref_features)[0]
            control = control_embedding(self.cn, manifold)
            res = self.cn(z, tt, text_emb, control, guidance=wt, strength=self.strength)
        eps = self.den(z, tt, text_emb, guidance=wt, residuals=res)
        x0 = (z - self.s1a * eps) / self.sa
        z0 = self.c_out * x0 + self.c_skip * z
        return self.vae.decode(z0 * self.lat_std + self.lat_mean, self.frames)


# ---- export, inputs, checks --------------------------------------------------------------------------------------
def write_bin(path, x):
    np.ascontiguousarray(x.detach().numpy(), dtype="<f4").tofile(path)


def export_graph(out_dir, name, module, inputs, input_names, output_names, manifest):
    """Export `module` traced on `inputs` (tuple of tensors), write them and PyTorch's outputs."""
    module.eval()
    with torch.no_grad():
        outs = module(*inputs)
    outs = outs if isinstance(outs, tuple) else (outs,)
    path = os.path.join(out_dir, name + ".onnx")
    with torch.no_grad():
        torch.onnx.export(module, inputs, path, opset_version=OPSET, input_names=input_names,
                          output_names=output_names, do_constant_folding=True)
    entry = {"onnx": name + ".onnx", "inputs": [], "outputs": []}
    for key, names, tensors in (("inputs", input_names, inputs), ("outputs", output_names, outs)):
        for n, x in zip(names, tensors):
            f = "%s.%s.bin" % (name, n)
            write_bin(os.path.join(out_dir, f), x)
            entry[key].append({"name": n, "shape": list(x.shape), "file": f})
    manifest["graphs"][name] = entry
    print("  %-20s %7.1f MB  %s -> %s" % (name, os.path.getsize(path) / 2 ** 20,
                                          ", ".join("%s%s" % (n, list(x.shape)) for n, x in zip(input_names, inputs)),
                                          ", ".join("%s%s" % (n, list(x.shape)) for n, x in zip(output_names, outs))))
    return outs


CHECK_TOL = 1e-4  # relative to 1 + max |x|: float32 graphs against the module they replace


def check(what, got, want):
    """Prints the largest difference of a replacement / graph against the module; fails beyond CHECK_TOL."""
    d, scale = float((got - want).abs().max()), float(want.abs().max())
    print("  check %-44s max |diff| %.3g (max |x| %.3g)" % (what, d, scale))
    if not d <= CHECK_TOL * (1.0 + scale):
        raise SystemExit("export_onnx: %s differs by %.3g (tolerance %.3g)" % (what, d, CHECK_TOL * (1.0 + scale)))
    return d


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", default="build-bench/paper_model")
    ap.add_argument("--out", default="build-bench/onnx")
    ap.add_argument("--frames", type=int, default=196)
    ap.add_argument("--seed", type=int, default=123)
    ap.add_argument("--graphs", default="denoiser,controlnet_denoiser,vae_decoder,phase_extraction,lcm1,lcm1+control")
    args = ap.parse_args(argv)
    torch.set_num_threads(int(os.environ.get("OMP_NUM_THREADS", "1")))
    graphs = [g for g in args.graphs.split(",") if g]
    os.makedirs(args.out, exist_ok=True)
    m = Model(args.model)
    comps = m.meta["components"]
    frames = min(args.frames, comps["vae"]["config"]["max_frames"])
    n, ld = m.vae.tokens_for(frames), m.vae.cfg["latent_dim"]
    tdim = comps["text_encoder"]["config"]["text_dim"]
    s, sch = m.meta["sampling"], m.meta["schedule"]

    # Seeded inputs, shared by the graphs so that the components see the pipeline's kind of values. z is the
    # pipeline's z_T for --seed (bpc_ref.rng, the stream bpc's C++ draws too).
    g = torch.Generator().manual_seed(args.seed)
    emb = torch.randn(1, tdim, generator=g) * 0.5
    z = torch.from_numpy(Rng(args.seed).normal(n * ld)).reshape(1, n, ld)
    t_lcm = torch.tensor([float(sch["lcm_timesteps"]["1"][0])])
    w = torch.tensor([float(s["lcm_guidance"])])
    with torch.no_grad():
        ref = m.generate(emb[0], frames, 99, "lcm", steps=1)[None]  # the reference motion: an LCM generation
    manifest = {"model": os.path.abspath(args.model), "model_name": m.meta.get("name", ""), "frames": frames,
                "opset": OPSET, "torch": torch.__version__, "graphs": {}}
    print("ONNX export of %s (%d frames, latent %d x %d) into %s" % (args.model, frames, n, ld, args.out))

    with torch.no_grad():
        phase_mod = PhaseExtraction(m.extractor) if m.extractor is not None else None
        control = None
        if phase_mod is not None and "lcm" in m.controlnets:
            # the module path vs the export-friendly equivalents
            man = phase_mod(ref)[0]
            from .phase import manifold as manifold_ref
            check("phase_extraction vs PhaseExtractor.extract", man,
                  manifold_ref(m.extractor.extract(ref), phase_mod.with_offset))
            control = control_embedding(m.controlnets["lcm"], man)
            check("control_embedding (pool as matmul) vs module", control,
                  m.controlnets["lcm"].control_embedding(man, torch.tensor([frames])))

    for name in graphs:
        if name == "denoiser":
            export_graph(args.out, name, DenoiserCall(m.denoisers["lcm"]), (z, t_lcm, emb, w),
                         ["z", "timestep", "text_emb", "guidance"], ["eps"], manifest)
        elif name == "controlnet_denoiser":
            export_graph(args.out, name, ControlNetDenoiserCall(m.controlnets["lcm"], m.denoisers["lcm"],
                                                                float(s["control_strength"])),
                         (z, t_lcm, emb, w, control), ["z", "timestep", "text_emb", "guidance", "control"], ["eps"],
                         manifest)
        elif name == "vae_decoder":
            export_graph(args.out, name, VaeDecode(m.vae, frames), (z,), ["z"], ["features"], manifest)
        elif name == "phase_extraction":
            export_graph(args.out, name, phase_mod, (ref,), ["features"], ["manifold", "A", "F", "B"], manifest)
        elif name == "lcm1":
            (out,) = export_graph(args.out, name, Lcm1(m, frames, False), (emb, z), ["text_emb", "z"], ["features"],
                                  manifest)
            with torch.no_grad():  # the graph module against pipeline.Model.generate (same seed: same z_T)
                check("lcm1 vs pipeline.Model.generate", out[0], m.generate(emb[0], frames, args.seed, "lcm", steps=1))
        elif name == "lcm1+control":
            (out,) = export_graph(args.out, name, Lcm1(m, frames, True), (emb, z, ref), ["text_emb", "z", "ref_features"],
                                  ["features"], manifest)
            with torch.no_grad():
                from .phase import manifold as manifold_ref
                ph = manifold_ref(m.extract_phase(ref[0]), phase_mod.with_offset)
                check("lcm1+control vs pipeline.Model.generate", out[0],
                      m.generate(emb[0], frames, args.seed, "lcm", steps=1, phase=ph))
        else:
            raise SystemExit("export_onnx: unknown graph %r" % name)
    with open(os.path.join(args.out, "manifest.json"), "w") as f:
        json.dump(manifest, f, indent=1)
    print("wrote %s" % os.path.join(args.out, "manifest.json"))


if __name__ == "__main__":
    main()
