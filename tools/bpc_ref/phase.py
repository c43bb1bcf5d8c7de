"""Body-part phase: extraction (A, F, S, B per part, channel and frame), the phase manifold (eq. 6)
and the user edits (amplitude scale, frequency scale, shift, offset, optionally in a frame range).

Manifold layout, per frame: for part p (in PARTS order), channel k: [A cos(2 pi S), A sin(2 pi S)],
followed, when the model carries offsets, by the B of every (part, channel) in the same order.
"""
import math

import torch

from .models import PeriodicAutoencoder, centred_windows

PARTS = ["left_up", "right_up", "left_low", "right_low", "trunk"]


def _local_vel_start(skel_json):
    return {g["name"]: g for g in skel_json["feature_groups"]}["local_vel"]["start"]


def part_feature_indices(skel_json):
    """Feature indices of each body part's root-frame joint velocities (the phase extractor's input), from the
    skeleton description (data/skeleton.json: feature_groups, joints, body_parts)."""
    start, joints = _local_vel_start(skel_json), skel_json["joints"]
    return {p: [start + 3 * joints.index(j) + c for j in skel_json["body_parts"][p] for c in range(3)] for p in PARTS}


def root_velocity_indices(skel_json):
    """The root joint's (joint 0, Hips) three velocity features: the reference of the root-relative input."""
    start = _local_vel_start(skel_json)
    return [start + c for c in range(3)]


ALIASES = {"left_arm": ["left_up"], "right_arm": ["right_up"], "left_leg": ["left_low"], "right_leg": ["right_low"],
           "arms": ["left_up", "right_up"], "legs": ["left_low", "right_low"], "all": list(PARTS)}
ALIASES.update({p: [p] for p in PARTS})


def resolve_part(name):
    """Body-part name or alias -> list of part names. Raises ValueError naming the unknown part."""
    if name not in ALIASES:
        raise ValueError("unknown body part %r (known: %s)" % (name, ", ".join(sorted(ALIASES))))
    return ALIASES[name]


class PhaseExtractor(torch.nn.Module):
    """One periodic autoencoder per body part, fed the normalised root-frame velocities of that part's
    joints. cfg: {"parts": {part: [feature indices]}, "pae": PAE cfg without in_channels, "with_offset": bool,
    optional "root_relative": [3 feature indices of the root joint's velocity]}.

    With root_relative, a part's input is its joints' velocity minus the root joint's, in raw units over the
    joint's own std: f[idx] - ref_scale * f[ref] + ref_offset in normalised features (buffers ref_scale_<part>,
    ref_offset_<part>, set from the dataset statistics by set_input_stats and saved with the weights). The plain
    velocities carry the whole body's travel and bounce, which swamps a part's own rhythm (a slowed leg reads as
    the root's unchanged step bounce; docs/control_training.md, "Fifth round")."""

    def __init__(self, cfg):
        super().__init__()
        self.cfg = dict(cfg)
        self.parts = torch.nn.ModuleDict()
        for p in PARTS:
            pcfg = dict(cfg["pae"], in_channels=len(cfg["parts"][p]))
            self.parts[p] = PeriodicAutoencoder(pcfg)
        ref = cfg.get("root_relative")
        if ref is not None and len(ref) != 3:
            raise ValueError("phase extractor root_relative must list the root's 3 velocity features, got %r" % (ref,))
        for p in PARTS:
            idx = cfg["parts"][p]
            self.register_buffer("idx_" + p, torch.tensor(idx, dtype=torch.long), persistent=False)
            if ref is not None:
                # channel c of the part is axis (c mod 3) of one of its joints: its reference is the root's axis
                self.register_buffer("ref_" + p, torch.tensor([ref[c % 3] for c in range(len(idx))]), persistent=False)
                self.register_buffer("ref_scale_" + p, torch.zeros(len(idx)))
                self.register_buffer("ref_offset_" + p, torch.zeros(len(idx)))

    def set_input_stats(self, mean, std):
        """Root-relative input coefficients from the feature normalisation (mean, std [nfeats] tensors):
        (raw_j - raw_root) / std_j = f_j - (std_root / std_j) f_root + (mean_j - mean_root) / std_j."""
        if self.cfg.get("root_relative") is None:
            return
        for p in PARTS:
            idx, ref = getattr(self, "idx_" + p), getattr(self, "ref_" + p)
            getattr(self, "ref_scale_" + p).copy_(std[ref] / std[idx])
            getattr(self, "ref_offset_" + p).copy_((mean[idx] - mean[ref]) / std[idx])

    def part_input(self, feats, part):
        """feats [B, T, nfeats] normalised -> [B, T, C_part]."""
        x = feats[..., getattr(self, "idx_" + part)]
        if self.cfg.get("root_relative") is not None:
            x = x - getattr(self, "ref_scale_" + part) * feats[..., getattr(self, "ref_" + part)] \
                + getattr(self, "ref_offset_" + part)
        return x

    def extract(self, feats, frame_stride=1):
        """Per-frame parameters. feats [B, T, nfeats] -> dict of A, F, S, B each [B, T', 5, K]
        (T' = ceil(T / frame_stride); windows centred on frames 0, stride, 2 stride, ...)."""
        n = self.cfg["pae"]["window"]
        out = {"A": [], "F": [], "S": [], "B": []}
        for p in PARTS:
            v = self.part_input(feats, p)
            win = centred_windows(v, n)[:, ::frame_stride]  # [B, T', C, n]
            b, t, c, _ = win.shape
            pae = self.parts[p]
            a, f, s, o = pae.parameters_of(pae.latent(win.reshape(b * t, c, n)))
            for key, val in zip("AFSB", (a, f, s, o)):
                out[key].append(val.reshape(b, t, -1))
        return {k: torch.stack(v, dim=2) for k, v in out.items()}


def manifold(params, with_offset=False):
    """params dict A, S (and B) [..., T, 5, K] -> P [..., T, 5*K*2 (+ 5*K)] (eq. 6, evaluated per frame)."""
    a, s = params["A"], params["S"]
    ang = 2 * math.pi * s
    m = torch.stack([a * torch.cos(ang), a * torch.sin(ang)], dim=-1)  # [..., T, 5, K, 2]
    m = m.flatten(-3)
    if with_offset:
        m = torch.cat([m, params["B"].flatten(-2)], dim=-1)
    return m


def _wrap(x):
    """Wrap phase differences (cycles) into [-0.5, 0.5)."""
    return x - torch.floor(x + 0.5)


def edit_weights(n_frames, start=None, end=None, blend=0):
    """Per-frame weight of an edit: 1 inside [start, end), 0 outside, linear ramps of `blend` frames
    just outside each edge."""
    w = torch.zeros(n_frames, dtype=torch.float64)
    start = 0 if start is None else start
    end = n_frames if end is None else end
    if not (0 <= start < end <= n_frames):
        raise ValueError("edit frame range [%d, %d) is outside the clip of %d frames" % (start, end, n_frames))
    w[start:end] = 1.0
    for i in range(1, blend + 1):
        val = 1.0 - i / (blend + 1)
        if start - i >= 0:
            w[start - i] = val
        if end - 1 + i < n_frames:
            w[end - 1 + i] = val
    return w


def apply_edits(params, edits, with_offset=False):
    """params: dict A, F, S, B of [T, 5, K] (one clip). edits: list of dicts
    {part, kind in A|F|S|B, op in scale|add, value, channel (None = all), start, end, blend}.
    Amplitude: A *= value; frequency: F *= value and the phase is re-integrated so that its per-frame
    advance is scaled; shift: S += value (cycles); offset: B += value. Returns a new dict."""
    out = {k: v.clone() for k, v in params.items()}
    t_len = out["A"].shape[0]
    for e in edits:
        kind = e["kind"]
        if not math.isfinite(e["value"]):
            raise ValueError("edit of %s.%s: value must be finite" % (e["part"], kind))
        if kind == "B" and not with_offset:
            raise ValueError("edit of the offset B: this model's phase manifold does not carry B")
        if kind not in ("A", "F", "S", "B"):
            raise ValueError("unknown phase parameter %r (A, F, S or B)" % kind)
        w = edit_weights(t_len, e.get("start"), e.get("end"), e.get("blend", 0)).to(out["A"].dtype)
        n_ch = out["A"].shape[-1]
        if e.get("channel") is not None and not 0 <= e["channel"] < n_ch:
            raise ValueError("edit channel %d: the model has %d phase channels per part" % (e["channel"], n_ch))
        channels = [e["channel"]] if e.get("channel") is not None else list(range(n_ch))
        for part in resolve_part(e["part"]):
            p = PARTS.index(part)
            for k in channels:
                if kind == "A":
                    out["A"][:, p, k] *= 1 + w * (e["value"] - 1)
                elif kind == "B":
                    out["B"][:, p, k] += w * e["value"]
                elif kind == "S":
                    out["S"][:, p, k] += w * e["value"]
                else:
                    scale = 1 + w * (e["value"] - 1)
                    out["F"][:, p, k] *= scale
                    s = out["S"][:, p, k]
                    step = _wrap(s[1:] - s[:-1]) * scale[1:]
                    out["S"][:, p, k] = torch.cat([s[:1], s[:1] + torch.cumsum(step, 0)])
    return out


def parse_edit(text):
    """'right_arm.A*=1.5', 'legs.F*=0.5', 'right_arm.S+=0.125', optional '@start:end[:blend]' suffix
    and '.k' channel: 'right_arm.A.0*=2@10:60:5'. Raises ValueError with the offending text."""
    import re
    m = re.fullmatch(r"([a-z_]+)\.([AFSB])(?:\.(\d+))?(\*=|\+=)([-+0-9.eE]+)(?:@(\d+):(\d+)(?::(\d+))?)?", text.strip())
    if not m:
        raise ValueError("cannot parse edit %r (expected e.g. right_arm.A*=1.5 or legs.S+=0.125)" % text)
    part, kind, ch, op, val, s, e, b = m.groups()
    try:
        resolve_part(part)
        value = float(val)
    except ValueError as err:
        raise ValueError("edit %r: %s" % (text, "bad number %r" % val if "part" not in str(err) else err))
    if not math.isfinite(value):
        raise ValueError("edit %r: value must be finite" % text)
    if (kind in "AF") != (op == "*="):
        raise ValueError("edit %r: A and F are scaled (*=), S and B are shifted (+=)" % text)
    return {"part": part, "kind": kind, "channel": None if ch is None else int(ch), "value": value,
            "start": None if s is None else int(s), "end": None if e is None else int(e), "blend": int(b or 0)}
