"""T2M-style text-motion evaluator: a text encoder and a motion encoder trained contrastively (train split
only) so that the protocol metrics of `bpc_ref.metrics` (FID, R-precision, MM Dist, Diversity,
MultiModality) can be computed on the Bandai-Namco captions.

    PYTHONPATH=tools /usr/bin/python3 -m bpc_ref.evaluator train --cache cache/motion --out data/evaluator
    PYTHONPATH=tools /usr/bin/python3 -m bpc_ref.evaluator real  --cache cache/motion --split test
    PYTHONPATH=tools /usr/bin/python3 -m bpc_ref.evaluator eval  --cache cache/motion --gen DIR [--captions J]

Model (every size in config.json; see docs/evaluation.md):
  text:   own vocabulary (words of the train captions + <pad>, <unk>) -> Embedding(V, 64) -> bi-GRU(128) ->
          cat(final fwd, final bwd) -> Linear(256, 256) -> LeakyReLU -> Linear(256, D)
  motion: normalised features without foot contacts (253 dims, as T2M drops its 4 contact dims) ->
          Conv1d(253, 128, 4, stride 2, pad 1) -> LeakyReLU -> Conv1d(128, 128, 4, 2, 1) -> LeakyReLU ->
          bi-GRU(128) over the valid (T // 4) steps -> cat(final fwd, bwd) -> Linear -> LeakyReLU -> Linear(.., D)
  Both outputs are L2-normalised and multiplied by `radius` (10): embeddings lie on a sphere of radius 10.
Loss: symmetric InfoNCE (temperature 0.1 on cosine similarity) with in-batch negatives, where pairs that
share the (content, style) label are removed from the negatives (their captions are paraphrases of each
other); `--loss margin` gives the T2M contrastive loss (d^2 for true pairs, relu(10 - d)^2 for shuffled
negatives) instead. Early stop on the val split's R-precision (top-1 + top-2 + top-3).
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import re
import sys
import time
from typing import Dict, List, Optional, Sequence

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

from . import metrics as M
from .dataset import load_split, load_stats
from .skeleton import REPO_ROOT, load_skeleton

FORMAT_VERSION = 1
_WORD = re.compile(r"[a-z]+")
PAD, UNK = "<pad>", "<unk>"

DEFAULTS = dict(word_dim=64, text_hidden=128, conv_dim=128, motion_hidden=128, embed_dim=128, radius=10.0,
                temperature=0.1, margin=10.0, loss="infonce", drop_contacts=True)


def tokenize(caption: str) -> List[str]:
    return _WORD.findall(caption.lower())


def build_vocab(captions: Sequence[str]) -> List[str]:
    words = sorted({w for c in captions for w in tokenize(c)})
    return [PAD, UNK] + words


def motion_input_dims(skel=None, drop_contacts: bool = True) -> List[int]:
    skel = skel or load_skeleton()
    dims = list(range(skel.feature_dim))
    if drop_contacts:
        fc = skel.groups["foot_contact"]
        dims = [d for d in dims if not (fc.start <= d < fc.stop)]
    return dims


# ----------------------------------------------------------------------------------------------------------
# models


class TextEncoder(nn.Module):
    def __init__(self, vocab_size: int, word_dim: int, hidden: int, out_dim: int):
        super().__init__()
        self.embed = nn.Embedding(vocab_size, word_dim, padding_idx=0)
        self.gru = nn.GRU(word_dim, hidden, batch_first=True, bidirectional=True)
        self.out = nn.Sequential(nn.Linear(2 * hidden, 2 * hidden), nn.LeakyReLU(0.2), nn.Linear(2 * hidden, out_dim))

    def forward(self, tokens: torch.Tensor, lengths: torch.Tensor) -> torch.Tensor:
        x = self.embed(tokens)
        packed = nn.utils.rnn.pack_padded_sequence(x, lengths.cpu().clamp(min=1), batch_first=True,
                                                   enforce_sorted=False)
        _, h = self.gru(packed)                      # [2, B, H]
        return self.out(torch.cat([h[0], h[1]], -1))


class MotionEncoder(nn.Module):
    def __init__(self, in_dim: int, conv_dim: int, hidden: int, out_dim: int):
        super().__init__()
        self.conv = nn.Sequential(nn.Conv1d(in_dim, conv_dim, 4, 2, 1), nn.LeakyReLU(0.2),
                                  nn.Conv1d(conv_dim, conv_dim, 4, 2, 1), nn.LeakyReLU(0.2))
        self.gru = nn.GRU(conv_dim, hidden, batch_first=True, bidirectional=True)
        self.out = nn.Sequential(nn.Linear(2 * hidden, 2 * hidden), nn.LeakyReLU(0.2), nn.Linear(2 * hidden, out_dim))

    def forward(self, x: torch.Tensor, lengths: torch.Tensor) -> torch.Tensor:
        """x [B, T, in_dim] normalised (padding zero), lengths [B] -> [B, out_dim]."""
        h = x.transpose(1, 2)
        lo = lengths
        for i in range(0, len(self.conv), 2):       # zero the outputs past each clip's length so that a
            h = self.conv[i + 1](self.conv[i](h))   # padded batch gives the same result as single clips
            lo = torch.div(lo, 2, rounding_mode="floor").clamp(min=1)
            h = h * (torch.arange(h.shape[-1])[None] < lo[:, None])[:, None].to(h.dtype)
        h = h.transpose(1, 2)
        packed = nn.utils.rnn.pack_padded_sequence(h, lo.cpu(), batch_first=True, enforce_sorted=False)
        _, hn = self.gru(packed)
        return self.out(torch.cat([hn[0], hn[1]], -1))


# ----------------------------------------------------------------------------------------------------------
# the evaluator (encoders + vocabulary + normalisation)


class Evaluator:
    def __init__(self, cfg: dict, mean: np.ndarray, std: np.ndarray, text: Optional[TextEncoder] = None,
                 motion: Optional[MotionEncoder] = None):
        self.cfg = cfg
        self.vocab = cfg["vocab"]
        self.word_index = {w: i for i, w in enumerate(self.vocab)}
        self.dims = np.asarray(cfg["motion_dims"], dtype=np.int64)
        self.mean = np.asarray(mean, np.float32)
        self.std = np.asarray(std, np.float32)
        self.text = text or TextEncoder(len(self.vocab), cfg["word_dim"], cfg["text_hidden"], cfg["embed_dim"])
        self.motion = motion or MotionEncoder(len(self.dims), cfg["conv_dim"], cfg["motion_hidden"],
                                              cfg["embed_dim"])
        self.radius = float(cfg["radius"])
        self.unknown_words: Dict[str, int] = {}

    # --- inputs
    def encode_tokens(self, captions: Sequence[str]):
        ids = []
        for c in captions:
            toks = tokenize(c)
            row = []
            for w in toks:
                if w not in self.word_index:
                    self.unknown_words[w] = self.unknown_words.get(w, 0) + 1
                row.append(self.word_index.get(w, 1))
            ids.append(row or [1])
        L = max(len(r) for r in ids)
        tok = torch.zeros(len(ids), L, dtype=torch.long)
        for i, r in enumerate(ids):
            tok[i, :len(r)] = torch.tensor(r)
        return tok, torch.tensor([len(r) for r in ids])

    def motion_batch(self, feats: Sequence[np.ndarray]):
        """Unnormalised features [T, 257] each -> padded normalised [B, T, in_dim], lengths."""
        T = max(f.shape[0] for f in feats)
        x = np.zeros((len(feats), T, len(self.dims)), np.float32)
        for i, f in enumerate(feats):
            f = np.asarray(f, np.float32)
            if f.ndim != 2 or f.shape[1] != len(self.mean):
                raise ValueError(f"motion {i}: expected [T, {len(self.mean)}] features, got {f.shape}")
            x[i, :f.shape[0]] = ((f - self.mean) / self.std)[:, self.dims]
        return torch.from_numpy(x), torch.tensor([f.shape[0] for f in feats])

    # --- embeddings (torch, differentiable; used in training)
    def text_forward(self, tok, lengths):
        return self.radius * F.normalize(self.text(tok, lengths), dim=-1) if self.cfg["loss"] == "infonce" \
            else self.text(tok, lengths)

    def motion_forward(self, x, lengths):
        return self.radius * F.normalize(self.motion(x, lengths), dim=-1) if self.cfg["loss"] == "infonce" \
            else self.motion(x, lengths)

    # --- numpy API
    @torch.no_grad()
    def embed_texts(self, captions: Sequence[str], batch: int = 256) -> np.ndarray:
        self.text.eval()
        out = []
        for i in range(0, len(captions), batch):
            tok, ln = self.encode_tokens(captions[i:i + batch])
            out.append(self.text_forward(tok, ln).numpy())
        return np.concatenate(out, 0) if out else np.zeros((0, self.cfg["embed_dim"]), np.float32)

    @torch.no_grad()
    def embed_motions(self, feats: Sequence[np.ndarray], batch: int = 128) -> np.ndarray:
        """Unnormalised features [T, 257] (any T >= 4; trained on 24..196) -> [N, D]. Batches by length."""
        self.motion.eval()
        order = np.argsort([f.shape[0] for f in feats])
        out = np.zeros((len(feats), self.cfg["embed_dim"]), np.float32)
        for i in range(0, len(order), batch):
            sel = order[i:i + batch]
            x, ln = self.motion_batch([feats[j] for j in sel])
            out[sel] = self.motion_forward(x, ln).numpy()
        return out

    # --- files
    def save(self, out_dir: str, extra: Optional[dict] = None):
        os.makedirs(out_dir, exist_ok=True)
        files = {}
        for name, mod in (("text_encoder", self.text), ("motion_encoder", self.motion)):
            p = os.path.join(out_dir, f"{name}.npz")
            np.savez_compressed(p, **{k: v.detach().cpu().numpy() for k, v in mod.state_dict().items()})
            files[name] = p
        p = os.path.join(out_dir, "motion_stats.npz")
        np.savez(p, mean=self.mean, std=self.std)
        files["motion_stats"] = p
        cfg = dict(self.cfg)
        cfg["format_version"] = FORMAT_VERSION
        cfg["checksums"] = {os.path.basename(p): _sha256(p) for p in files.values()}
        if extra:
            cfg.update(extra)
        with open(os.path.join(out_dir, "config.json"), "w") as f:
            json.dump(cfg, f, indent=1)


def _sha256(path: str) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        h.update(f.read())
    return h.hexdigest()


def load_evaluator(weights_dir: str = os.path.join(REPO_ROOT, "data", "evaluator")) -> Evaluator:
    cfg_path = os.path.join(weights_dir, "config.json")
    if not os.path.exists(cfg_path):
        raise FileNotFoundError(f"{cfg_path} not found: train the evaluator with `python -m bpc_ref.evaluator "
                                f"train --cache cache/motion --out {weights_dir}`")
    with open(cfg_path) as f:
        cfg = json.load(f)
    for name, sha in cfg.get("checksums", {}).items():
        if _sha256(os.path.join(weights_dir, name)) != sha:
            raise ValueError(f"{weights_dir}/{name}: checksum mismatch with config.json")
    st = np.load(os.path.join(weights_dir, "motion_stats.npz"))
    ev = Evaluator(cfg, st["mean"], st["std"])
    for name, mod in (("text_encoder", ev.text), ("motion_encoder", ev.motion)):
        z = np.load(os.path.join(weights_dir, f"{name}.npz"))
        mod.load_state_dict({k: torch.from_numpy(z[k]) for k in z.files})
    ev.text.eval()
    ev.motion.eval()
    return ev


# ----------------------------------------------------------------------------------------------------------
# training


def contrastive_loss(t: torch.Tensor, m: torch.Tensor, labels: torch.Tensor, cfg: dict,
                     gen: torch.Generator) -> torch.Tensor:
    same = labels[:, None] == labels[None, :]
    eye = torch.eye(len(labels), dtype=torch.bool)
    if cfg["loss"] == "infonce":
        logits = (t @ m.T) / (cfg["radius"] ** 2 * cfg["temperature"])     # cosine / tau
        logits = logits.masked_fill(same & ~eye, float("-inf"))
        tgt = torch.arange(len(labels))
        return 0.5 * (F.cross_entropy(logits, tgt) + F.cross_entropy(logits.T, tgt))
    # T2M: positives d^2, shuffled negatives relu(margin - d)^2 (same-label negatives skipped)
    B = len(labels)
    shift = int(torch.randint(1, B, (1,), generator=gen))
    perm = (torch.arange(B) + shift) % B
    d_pos = (t - m).norm(dim=-1)
    d_neg = (t - m[perm]).norm(dim=-1)
    neg_ok = (labels != labels[perm]).float()
    neg = (F.relu(cfg["margin"] - d_neg) ** 2 * neg_ok).sum() / neg_ok.sum().clamp(min=1)
    return (d_pos ** 2).mean() + neg


def _label_ids(clips) -> np.ndarray:
    keys = sorted({(c["content"], c["style"]) for c in clips})
    idx = {k: i for i, k in enumerate(keys)}
    return np.array([idx[(c["content"], c["style"])] for c in clips])


def val_r_precision(ev: Evaluator, clips, seed: int = 0, times: int = 5) -> np.ndarray:
    rng = np.random.default_rng(seed)
    caps = [c["captions"][rng.integers(len(c["captions"]))] for c in clips]
    t = ev.embed_texts(caps)
    m = ev.embed_motions([c["features"] for c in clips])
    return np.mean([M.r_precision(t, m, 3, rng=np.random.default_rng(seed + k)) for k in range(times)], 0)


def train(cache: str, out: str, run_dir: str, epochs: int = 200, batch: int = 64, lr: float = 1e-3,
          patience: int = 12, max_minutes: float = 20.0, seed: int = 0, loss: str = "infonce",
          crop_prob: float = 0.3, threads: int = 1, log=print) -> dict:
    torch.set_num_threads(threads)
    t_start = time.time()
    os.makedirs(run_dir, exist_ok=True)
    ckpt_path = os.path.join(run_dir, "ckpt.pt")
    train_clips = load_split(cache, "train")
    val_clips = load_split(cache, "val")
    mean, std = load_stats(cache)
    cfg = dict(DEFAULTS)
    cfg["loss"] = loss
    cfg["vocab"] = build_vocab([cap for c in train_clips for cap in c["captions"]])
    cfg["motion_dims"] = motion_input_dims(drop_contacts=cfg["drop_contacts"])
    cfg["feature_dim"] = int(len(mean))
    torch.manual_seed(seed)
    ev = Evaluator(cfg, mean, std)
    params = list(ev.text.parameters()) + list(ev.motion.parameters())
    opt = torch.optim.AdamW(params, lr=lr, weight_decay=1e-4)
    state = {"epoch": 0, "best": -1.0, "best_epoch": -1, "bad": 0, "history": [], "wall_s": 0.0}
    if os.path.exists(ckpt_path):
        ck = torch.load(ckpt_path)
        if ck["cfg"]["vocab"] != cfg["vocab"] or ck["cfg"]["loss"] != cfg["loss"]:
            raise ValueError(f"{ckpt_path} was trained with another vocabulary/loss; remove it to restart")
        ev.text.load_state_dict(ck["text"])
        ev.motion.load_state_dict(ck["motion"])
        opt.load_state_dict(ck["opt"])
        state = ck["state"]
        log(f"[eval-train] resumed from {ckpt_path} at epoch {state['epoch']} (best {state['best']:.3f} "
            f"at {state['best_epoch']}, {state['wall_s']:.0f} s so far)")
    wall0 = state["wall_s"]
    labels_all = _label_ids(train_clips)
    n_params = sum(p.numel() for p in params)
    log(f"[eval-train] {len(train_clips)} train / {len(val_clips)} val clips, vocab {len(cfg['vocab'])}, "
        f"{n_params} parameters, loss {loss}")
    rng = np.random.default_rng(seed + 7919 * state["epoch"])
    gen = torch.Generator().manual_seed(seed + state["epoch"])
    lengths = np.array([c["features"].shape[0] for c in train_clips])
    stop_reason = "epochs"
    while state["epoch"] < epochs:
        ep = state["epoch"]
        ev.text.train()
        ev.motion.train()
        te = time.time()
        # length-bucketed batches (sorted in chunks of 8 batches) to limit padding, then shuffled
        perm = rng.permutation(len(train_clips))
        chunk = batch * 8
        batches = []
        for i in range(0, len(perm), chunk):
            c = perm[i:i + chunk]
            c = c[np.argsort(lengths[c])]
            batches += [c[j:j + batch] for j in range(0, len(c), batch) if len(c[j:j + batch]) >= 8]
        rng.shuffle(batches)
        tot, nb = 0.0, 0
        for b in batches:
            feats = []
            for j in b:
                f = train_clips[j]["features"]
                L = f.shape[0]
                if rng.random() < crop_prob and L > 30:
                    n = int(rng.integers(max(24, int(0.75 * L)), L + 1))
                    s = int(rng.integers(0, L - n + 1))
                    f = f[s:s + n]
                feats.append(f)
            caps = [train_clips[j]["captions"][rng.integers(len(train_clips[j]["captions"]))] for j in b]
            x, ln = ev.motion_batch(feats)
            tok, tl = ev.encode_tokens(caps)
            t = ev.text_forward(tok, tl)
            m = ev.motion_forward(x, ln)
            loss_v = contrastive_loss(t, m, torch.from_numpy(labels_all[b]), cfg, gen)
            opt.zero_grad()
            loss_v.backward()
            torch.nn.utils.clip_grad_norm_(params, 1.0)
            opt.step()
            tot += float(loss_v)
            nb += 1
        rp = val_r_precision(ev, val_clips)
        score = float(rp.sum())
        state["epoch"] = ep + 1
        state["wall_s"] = wall0 + (time.time() - t_start)
        rec = {"epoch": ep + 1, "loss": tot / max(nb, 1), "val_top1": float(rp[0]), "val_top2": float(rp[1]),
               "val_top3": float(rp[2]), "epoch_s": time.time() - te, "wall_s": state["wall_s"]}
        state["history"].append(rec)
        improved = score > state["best"]
        if improved:
            state["best"], state["best_epoch"], state["bad"] = score, ep + 1, 0
            ev.save(out, {"training": {"best_epoch": ep + 1, "val_r_precision": [float(v) for v in rp],
                                       "wall_s": round(state["wall_s"], 1), "train_clips": len(train_clips),
                                       "seed": seed, "lr": lr, "batch": batch, "crop_prob": crop_prob,
                                       "data": "Bandai-Namco-Research-Motiondataset 1+2 (CC BY-NC 4.0), "
                                               "train split only"}})
        else:
            state["bad"] += 1
        log(f"[eval-train] epoch {ep + 1:3d} loss {rec['loss']:.4f} val R@1/2/3 {rp[0]:.3f}/{rp[1]:.3f}/"
            f"{rp[2]:.3f}{' *' if improved else ''}  {rec['epoch_s']:.1f} s/epoch, wall {state['wall_s']:.0f} s")
        torch.save({"cfg": cfg, "text": ev.text.state_dict(), "motion": ev.motion.state_dict(),
                    "opt": opt.state_dict(), "state": state}, ckpt_path + ".tmp")
        os.replace(ckpt_path + ".tmp", ckpt_path)
        if state["bad"] >= patience:
            stop_reason = f"early stop (no val improvement for {patience} epochs)"
            break
        if state["wall_s"] > max_minutes * 60:
            stop_reason = f"wall-time limit {max_minutes} min"
            break
    log(f"[eval-train] done: {stop_reason}; best epoch {state['best_epoch']} (val R@1+2+3 {state['best']:.3f}); "
        f"wall {state['wall_s']:.0f} s -> {out}")
    return state


# ----------------------------------------------------------------------------------------------------------
# evaluation drivers


def evaluate_real(clips, ev: Evaluator, times: int = M.REPEAT_TIMES, seed: int = 0,
                  query: str = "text") -> Dict[str, tuple]:
    """The Real row: real motions vs their own captions (a new caption draw per repetition); FID between two
    random halves of the clips, split by source file so mirrored copies / windows stay together."""
    m = ev.embed_motions([c["features"] for c in clips])
    rng = np.random.default_rng(seed)
    caps_per_rep = [[c["captions"][rng.integers(len(c["captions"]))] for c in clips] for _ in range(times)]
    all_caps = sorted({x for caps in caps_per_rep for x in caps})
    temb = dict(zip(all_caps, ev.embed_texts(all_caps)))
    sources = sorted({c["source"] for c in clips})
    src = np.array([sources.index(c["source"]) for c in clips])

    def halves(r):
        h = np.random.default_rng(seed + 17 + r).permutation(len(sources)) % 2
        return m[h[src] == 0], m[h[src] == 1]

    return M.run_protocol(lambda r: np.stack([temb[x] for x in caps_per_rep[r]]), lambda r: m, m, times, seed,
                          fid_real_fn=halves, query=query)


def load_generated(gen_dir: str, captions_json: Optional[str] = None) -> List[dict]:
    """Records {file, caption, text_id, repeat, mm, features} of a directory of generated motions.

    captions JSON (default gen_dir/captions.json): a list of {"file": "x.npy", "caption": str,
    optional "text_id": str, "repeat": int (default 0), "mm": bool (default false)} or a dict
    {"x.npy": caption}. Each .npy is [T, 257] float32 unnormalised features (the cache layout)."""
    captions_json = captions_json or os.path.join(gen_dir, "captions.json")
    if not os.path.exists(captions_json):
        raise FileNotFoundError(f"{captions_json} not found (see docs/evaluation.md for the input format)")
    with open(captions_json) as f:
        j = json.load(f)
    if isinstance(j, dict):
        j = [{"file": k, "caption": v} for k, v in j.items()]
    recs = []
    for i, r in enumerate(j):
        if "file" not in r or "caption" not in r:
            raise ValueError(f"{captions_json}: record {i} needs 'file' and 'caption'")
        p = os.path.join(gen_dir, r["file"])
        feat = np.load(p).astype(np.float32)
        if feat.ndim != 2:
            raise ValueError(f"{p}: expected [T, D] features, got {feat.shape}")
        recs.append({"file": r["file"], "caption": r["caption"], "text_id": str(r.get("text_id", r["file"])),
                     "repeat": int(r.get("repeat", 0)), "mm": bool(r.get("mm", False)), "features": feat})
    return recs


def evaluate_generated(recs: List[dict], ev: Evaluator, real_clips, times: int = M.REPEAT_TIMES,
                       seed: int = 0, query: str = "text") -> Dict[str, tuple]:
    """Metrics of generated motions (see load_generated). Main set = records with mm false; if it holds
    several `repeat` values, repetition r uses repeat r % n_repeats (T2M regenerates per repetition), else the
    one set is re-grouped each time. FID against all real clips. MultiModality from the mm records grouped by
    text_id (groups cut to the smallest group size, >= 2)."""
    return M.evaluate([r["features"] for r in recs], [r["caption"] for r in recs], ev,
                      real_motions=[c["features"] for c in real_clips],
                      repeats=[r["repeat"] for r in recs], mm=[r["mm"] for r in recs],
                      text_ids=[r["text_id"] for r in recs], times=times, seed=seed, query=query)


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m bpc_ref.evaluator")
    sub = ap.add_subparsers(dest="cmd", required=True)
    t = sub.add_parser("train", help="train the evaluator (train split; early stop on val R-precision)")
    t.add_argument("--cache", default=os.path.join(REPO_ROOT, "cache", "motion"))
    t.add_argument("--out", default=os.path.join(REPO_ROOT, "data", "evaluator"))
    t.add_argument("--run-dir", default=os.path.join(REPO_ROOT, "runs", "evaluator"),
                   help="resumable checkpoint + log (not committed)")
    t.add_argument("--epochs", type=int, default=200)
    t.add_argument("--batch", type=int, default=64)
    t.add_argument("--lr", type=float, default=1e-3)
    t.add_argument("--patience", type=int, default=12)
    t.add_argument("--max-minutes", type=float, default=20.0)
    t.add_argument("--loss", choices=["infonce", "margin"], default="infonce")
    t.add_argument("--crop-prob", type=float, default=0.3)
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--threads", type=int, default=1)
    for name, hlp in (("real", "Real row: real motions of a split vs their own captions"),
                      ("eval", "generated motions (a directory of .npy + captions JSON)")):
        e = sub.add_parser(name, help=hlp)
        e.add_argument("--cache", default=os.path.join(REPO_ROOT, "cache", "motion"))
        e.add_argument("--weights", default=os.path.join(REPO_ROOT, "data", "evaluator"))
        e.add_argument("--split", default="test")
        e.add_argument("--times", type=int, default=M.REPEAT_TIMES)
        e.add_argument("--seed", type=int, default=0)
        e.add_argument("--no-mirrored", action="store_true", help="drop the mirrored copies of the split")
        e.add_argument("--query", choices=["text", "motion"], default="text")
        e.add_argument("--json", help="write the results here")
        if name == "eval":
            e.add_argument("--gen", required=True)
            e.add_argument("--captions", default=None)
            e.add_argument("--name", default="generated")
    a = ap.parse_args(argv)
    torch.set_num_threads(getattr(a, "threads", 1))
    t0 = time.time()
    try:
        if a.cmd == "train":
            os.makedirs(a.run_dir, exist_ok=True)
            logf = open(os.path.join(a.run_dir, "train.log"), "a")

            def log(s):
                print(s, flush=True)
                logf.write(s + "\n")
                logf.flush()
            train(a.cache, a.out, a.run_dir, a.epochs, a.batch, a.lr, a.patience, a.max_minutes, a.seed, a.loss,
                  a.crop_prob, a.threads, log)
            return
        ev = load_evaluator(a.weights)
        clips = [c for c in load_split(a.cache, a.split) if not (a.no_mirrored and c["mirrored"])]
        if a.cmd == "real":
            res = evaluate_real(clips, ev, a.times, a.seed, a.query)
            name = f"Real ({a.split}, {len(clips)} clips)"
        else:
            recs = load_generated(a.gen, a.captions)
            res = evaluate_generated(recs, ev, clips, a.times, a.seed, a.query)
            name = a.name
    except (FileNotFoundError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)
    wall = time.time() - t0
    print("| method | R@1 | R@2 | R@3 | FID | MM Dist | Diversity | MModality |")
    print("|---|---|---|---|---|---|---|---|")
    print(M.format_row(name, res))
    if ev.unknown_words:
        print(f"[eval] words not in the evaluator vocabulary (mapped to <unk>): {ev.unknown_words}")
    print(f"[eval] {a.times} repetitions, wall {wall:.1f} s")
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"name": name, "metrics": res, "wall_s": wall, "times": a.times}, f, indent=1)


if __name__ == "__main__":
    main()
