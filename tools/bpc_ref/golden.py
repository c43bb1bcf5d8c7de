"""Golden files for the C++ tests: small random modules, float32-representable inputs, float64 outputs.

    PYTHONPATH=tools /usr/bin/python3 -m bpc_ref.golden --out data/golden [--only NAME ...] [--list]

Each case writes data/golden/<name>.npz (np.savez_compressed) with
    w.<state_dict name>   the module's parameters, float32 (exactly the values the reference used)
    in.<name>             inputs, float32 (masks as int64, 1 = padded)
    out.<name>            reference outputs computed in float64
so a C++ test loads WeightMap(npz.with_prefix("w.")), runs the kernel on in.*, compares with out.*.

Adding a case: write a function returning a dict of arrays and decorate it with @case("name"); use
`module_case(...)` helpers below. Model-level cases belong in a separate module (e.g. golden_models.py)
that imports `case` and the helpers from here; list it in EXTRA_MODULES so main() registers it.
Keep all golden files together under 2 MB (small sizes: d 16-32, a few layers, a few frames).
"""
import argparse
import importlib
import os
import zlib

import numpy as np
import torch
import torch.nn as tnn

from bpc_ref import nn as bnn

CASES = {}           # name -> (function, raw) ; raw cases write their own files
EXTRA_MODULES = ["bpc_ref.golden_models"]   # optional modules that register more cases


def case(name, raw=False):
    """Registers a golden case. A normal case returns {key: array}; a raw case gets (out_dir) and writes files."""
    def deco(fn):
        if name in CASES:
            raise ValueError("duplicate golden case %r" % name)
        CASES[name] = (fn, raw)
        return fn
    return deco


def generator(name):
    """A torch.Generator seeded from the case name (stable across runs and machines)."""
    g = torch.Generator()
    g.manual_seed(zlib.crc32(name.encode()))
    return g


def randn(g, *shape, scale=1.0):
    """float32 normal values returned as float64 (so they are exactly representable in float32)."""
    return (torch.randn(*shape, generator=g, dtype=torch.float32) * scale).double()


def randomize_(module, g):
    """Gives every parameter random float32-representable values (LayerNorm weight ~ 1 + 0.1 N, others
    ~ N / sqrt(fan-in)) and converts the module to float64."""
    with torch.no_grad():
        for name, p in module.named_parameters():
            if p.dim() == 1 and name.endswith("weight"):          # norm scales
                v = 1.0 + 0.1 * torch.randn(p.shape, generator=g)
            elif p.dim() == 1:                                     # biases
                v = 0.1 * torch.randn(p.shape, generator=g)
            else:
                fan_in = int(np.prod(p.shape[1:]))
                v = torch.randn(p.shape, generator=g) / np.sqrt(fan_in)
            p.copy_(v.float().double())
    return module.double().eval()


def weights(module, prefix="w."):
    """state_dict as float32 arrays under `prefix` (exact: values were float32-representable)."""
    return {prefix + k: f32(v) for k, v in module.state_dict().items()}


def f32(x):
    """float32 C-order array (the C++ reader refuses Fortran order, e.g. a saved transpose)."""
    return np.ascontiguousarray(x.detach().float().numpy() if torch.is_tensor(x) else np.asarray(x, dtype=np.float32))


def f64(x):
    """float64 C-order array."""
    return np.ascontiguousarray(x.detach().double().numpy() if torch.is_tensor(x) else np.asarray(x, dtype=np.float64))


def mask_array(m):
    return np.ascontiguousarray(m.detach().numpy().astype(np.int64))


def save(out_dir, name, arrays):
    """Writes <out_dir>/<name>.npz (deflate); every array must be C-contiguous."""
    for k, v in arrays.items():
        v = np.asarray(v)
        if v.ndim > 1 and not v.flags.c_contiguous:
            raise ValueError("golden %s: array %s is not C-contiguous" % (name, k))
    os.makedirs(out_dir, exist_ok=True)
    path = os.path.join(out_dir, name + ".npz")
    np.savez_compressed(path, **arrays)
    return path


# ----------------------------------------------------------------------------------------------- kernels

@case("linear")
def _linear():
    g = generator("linear")
    m = randomize_(tnn.Linear(12, 7), g)
    x = randn(g, 5, 12)
    return {**weights(m), "in.x": f32(x), "out.y": f64(m(x))}


@case("linear_nobias")
def _linear_nobias():
    g = generator("linear_nobias")
    m = randomize_(tnn.Linear(9, 6, bias=False), g)
    x = randn(g, 4, 9)
    return {**weights(m), "in.x": f32(x), "out.y": f64(m(x))}


@case("layer_norm")
def _layer_norm():
    g = generator("layer_norm")
    m = randomize_(tnn.LayerNorm(24), g)
    x = randn(g, 6, 24, scale=3.0) + 1.5
    return {**weights(m), "in.x": f32(x), "out.y": f64(m(x))}


@case("activations")
def _activations():
    g = generator("activations")
    x = torch.cat([randn(g, 4, 50, scale=3.0).flatten(), torch.tensor([0.0, -1e-3, 1e-3, -12.0, 12.0, -30.0])
                   .double()]).reshape(2, -1)
    return {"in.x": f32(x), "out.gelu": f64(bnn.gelu(x)), "out.silu": f64(torch.nn.functional.silu(x)),
            "out.elu": f64(torch.nn.functional.elu(x)), "out.softmax": f64(torch.softmax(x * 0.5, dim=-1)),
            "in.softmax_scale": np.float32(0.5)}


def _mha_case(name, d, h, tq, tk, cross):
    g = generator(name)
    m = randomize_(bnn.MultiheadAttention(d, h), g)
    x = randn(g, 1, tq, d)
    mem = randn(g, 1, tk, d) if cross else x
    mask = torch.zeros(1, mem.shape[1], dtype=torch.bool)
    mask[0, -2:] = True
    out = {**weights(m), "in.x": f32(x[0]), "in.mask": mask_array(mask[0])}
    if cross:
        out["in.memory"] = f32(mem[0])
    out["out.y"] = f64(m(x, mem, mem, mask)[0])
    out["out.y_nomask"] = f64(m(x, mem, mem, None)[0])
    return out


@case("mha_self")
def _mha_self():
    return _mha_case("mha_self", 16, 4, 7, 7, cross=False)


@case("mha_cross")
def _mha_cross():
    return _mha_case("mha_cross", 12, 3, 5, 6, cross=True)


def _conv_case(name, cin, cout, k, stride, padding, dilation, t, bias=True):
    g = generator(name)
    m = randomize_(tnn.Conv1d(cin, cout, k, stride=stride, padding=padding, dilation=dilation, bias=bias), g)
    x = randn(g, 1, cin, t)                       # PyTorch layout [B, C, T]
    y = m(x)
    geo = np.array([cin, cout, k, stride, padding, dilation, int(bias)], dtype=np.int64)
    return {**weights(m), "in.x": f32(x[0].T), "in.geometry": geo, "out.y": f64(y[0].T)}   # bpc layout [T, C]


@case("conv1d_window")
def _conv1d_window():
    """The phase extractor's shape: kernel 41 over a 41-frame window, padding 20."""
    return _conv_case("conv1d_window", 12, 4, 41, 1, 20, 1, 41)


@case("conv1d_strided")
def _conv1d_strided():
    return _conv_case("conv1d_strided", 5, 6, 3, 2, 2, 2, 17, bias=False)


@case("timestep_sinusoid")
def _timestep():
    t = torch.tensor([0.0, 1.0, 99.0, 499.0, 799.0, 999.0], dtype=torch.float64)
    return {"in.t": f32(t),
            "out.flip_32": f64(bnn.timestep_sinusoid(t, 32, True, 0.0)),
            "out.noflip_shift1_33": f64(bnn.timestep_sinusoid(t, 33, False, 1.0)),
            "out.flip_768": f64(bnn.timestep_sinusoid(t, 768, True, 0.0))}


@case("guidance_embedding")
def _guidance():
    w = torch.tensor([0.0, 1.0, 5.5, 7.5, 15.0], dtype=torch.float64)
    return {"in.w": f32(w), "out.dim256": f64(bnn.guidance_scale_embedding(w, 256)),
            "out.dim17": f64(bnn.guidance_scale_embedding(w, 17))}


# ----------------------------------------------------------------------------------------------- layers

D, H, FF, T, TK = 16, 4, 32, 9, 5


@case("encoder_layer")
def _encoder_layer():
    g = generator("encoder_layer")
    m = randomize_(bnn.EncoderLayer(D, H, FF), g)
    x = randn(g, 1, T, D)
    mask = torch.zeros(1, T, dtype=torch.bool)
    mask[0, -3:] = True
    return {**weights(m), "in.x": f32(x[0]), "in.mask": mask_array(mask[0]), "out.y": f64(m(x, None, mask)[0])}


@case("decoder_layer")
def _decoder_layer():
    g = generator("decoder_layer")
    m = randomize_(bnn.DecoderLayer(D, H, FF), g)
    x, mem = randn(g, 1, T, D), randn(g, 1, TK, D)
    mmask = torch.zeros(1, TK, dtype=torch.bool)
    mmask[0, -1] = True
    return {**weights(m), "in.x": f32(x[0]), "in.memory": f32(mem[0]), "in.memory_mask": mask_array(mmask[0]),
            "out.y": f64(m(x, mem, None, mmask)[0])}


def _skip_case(name, decoder, final_norm, n_layers, residual_none=()):
    g = generator(name)
    m = randomize_(bnn.SkipTransformer(D, H, FF, n_layers, decoder=decoder, final_norm=final_norm), g)
    x = randn(g, 1, T, D)
    mem = randn(g, 1, TK, D) if decoder else None
    mask = torch.zeros(1, T, dtype=torch.bool)
    mask[0, -2:] = True
    mmask = None
    res = [None if l in residual_none else randn(g, 1, T, D, scale=0.5) for l in range(n_layers)]
    out = {**weights(m), "in.x": f32(x[0]), "in.mask": mask_array(mask[0])}
    if decoder:
        mmask = torch.zeros(1, TK, dtype=torch.bool)
        mmask[0, -1] = True
        out["in.memory"] = f32(mem[0])
        out["in.memory_mask"] = mask_array(mmask[0])
    for l, r in enumerate(res):
        if r is not None:
            out["in.residual.%d" % l] = f32(r[0])
    y, blocks = m(x, mem, mask, mmask, residuals=res, return_blocks=True)
    out["out.y"] = f64(y[0])
    for l, b in enumerate(blocks):
        out["out.block.%d" % l] = f64(b[0])
    out["out.y_plain"] = f64(m(x, mem, mask, mmask)[0])     # no residuals
    return out


@case("skip_encoder")
def _skip_encoder():
    """Encoder variant as the ControlNet / VAE encoder use it: padding mask, residuals (block 1 none), no final norm."""
    return _skip_case("skip_encoder", decoder=False, final_norm=False, n_layers=5, residual_none=(1,))


@case("skip_decoder")
def _skip_decoder():
    """Decoder variant as the VAE decoder uses it: frame mask, memory with mask, residuals, final norm."""
    return _skip_case("skip_decoder", decoder=True, final_norm=True, n_layers=5)


# ----------------------------------------------------------------------------------------------- npz format

NPZ_SAMPLE = {
    "f4": np.arange(6, dtype="<f4").reshape(2, 3) / 4.0,
    "f8": np.array([1.5, -2.25, 1e-300, np.pi], dtype="<f8"),
    "i8": np.array([-3, 0, 2 ** 40], dtype="<i8"),
    "i4": np.array([[1, -2], [3, 2 ** 30]], dtype="<i4"),
    "scalar": np.array(2.5, dtype="<f4"),
    "empty": np.zeros((0, 3), dtype="<f4"),
    "cube": np.arange(24, dtype="<f4").reshape(2, 3, 4),
    "nested.name.weight": np.ones((1, 1), dtype="<f4"),
}


@case("npz_formats", raw=True)
def _npz_formats(out_dir):
    """npz_stored.npz (np.savez), npz_deflate.npz (np.savez_compressed), npy_v{1,2,3}.npy: the reader tests."""
    os.makedirs(out_dir, exist_ok=True)
    np.savez(os.path.join(out_dir, "npz_stored.npz"), **NPZ_SAMPLE)
    np.savez_compressed(os.path.join(out_dir, "npz_deflate.npz"), **NPZ_SAMPLE)
    for v in (1, 2, 3):
        with open(os.path.join(out_dir, "npy_v%d.npy" % v), "wb") as f:
            np.lib.format.write_array(f, NPZ_SAMPLE["cube"], version=(v, 0))


def main():
    torch.set_num_threads(1)
    for mod in EXTRA_MODULES:
        try:
            importlib.import_module(mod)
        except ModuleNotFoundError as e:
            if e.name != mod:
                raise
    # Run as `-m bpc_ref.golden` this file is __main__, while extra modules register into bpc_ref.golden.
    CASES.update(importlib.import_module("bpc_ref.golden").CASES)
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="data/golden")
    ap.add_argument("--only", nargs="*", help="case names to (re)generate")
    ap.add_argument("--list", action="store_true")
    args = ap.parse_args()
    if args.list:
        print("\n".join(sorted(CASES)))
        return
    names = args.only or sorted(CASES)
    for n in names:
        if n not in CASES:
            raise SystemExit("unknown golden case %r (have: %s)" % (n, ", ".join(sorted(CASES))))
        fn, raw = CASES[n]
        with torch.no_grad():
            if raw:
                fn(args.out)
                print("wrote", n)
            else:
                p = save(args.out, n, fn())
                print("wrote", p, os.path.getsize(p), "bytes")


if __name__ == "__main__":
    main()
