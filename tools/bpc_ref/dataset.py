"""Processed motion dataset: build command, loaders and a torch Dataset.

Build (writes cache/motion/):
    PYTHONPATH=tools /usr/bin/python3 -m bpc_ref.dataset build --src /tmp/bn --out cache/motion

Outputs:
  {split}.npz       features [N_rows, D] float32 (all clips concatenated), offsets [n+1] int64 (row starts),
                    lengths [n], content_id [n], style_id [n], mirrored [n] bool, window_start [n] (20 fps frame
                    of the source at which the window starts), source [n] (BVH stem)
  {split}.json      per clip: source, content, style, mirrored, window_start, captions (list[str])
  mean.npy, std.npy per-dimension stats over train (std averaged within each feature group, floor 1e-3)
  meta.json         counts, label names, skipped files, wall time, skeleton version
Splits are by source file: sha1(stem) -> first 8 hex digits as an int, mod 10: 0..7 train, 8 val, 9 test.
Mirrored copies (labels swapped) and windows of one file stay in the file's split.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import multiprocessing as mp
import os
import random
import sys
import time
from typing import Dict, List, Optional

import numpy as np

from .captions import captions_for
from .features import (canonicalize, load_bvh_motion, mirror_motion, motion_to_features,
                       recover_from_ric)
from .skeleton import load_skeleton, REPO_ROOT

SPLITS = ("train", "val", "test")
DATASET_DIRS = ("Bandai-Namco-Research-Motiondataset-1", "Bandai-Namco-Research-Motiondataset-2")
WINDOW_STRIDE = 98


def split_of(source: str) -> str:
    """Deterministic split of a source file (stem or path)."""
    stem = os.path.splitext(os.path.basename(source))[0]
    h = int(hashlib.sha1(stem.encode("utf-8")).hexdigest()[:8], 16) % 10
    return "train" if h < 8 else "val" if h == 8 else "test"


def _read_labels(cfg_file: str) -> List[str]:
    if not os.path.exists(cfg_file):
        raise FileNotFoundError(f"label file not found: {cfg_file}")
    with open(cfg_file) as f:
        return [ln.strip().split("_", 1)[1] if ln.strip().startswith("dataset-") else ln.strip()
                for ln in f if ln.strip()]


def list_sources(src: str):
    """[(bvh_path, content, style)] for both dataset parts, sorted. Clear errors for missing pieces."""
    if not os.path.isdir(src):
        raise FileNotFoundError(f"motion data directory not found: {src} (unpack "
                                f"shared/data/bandai-namco-motion.tar.xz there, or set --src / BPC_DATA)")
    items = []
    found = 0
    for d in DATASET_DIRS:
        root = os.path.join(src, d)
        if not os.path.isdir(root):
            continue
        found += 1
        contents = _read_labels(os.path.join(root, "cfg", "content_label.txt"))
        styles = _read_labels(os.path.join(root, "cfg", "style_label.txt"))
        ddir = os.path.join(root, "data")
        for fn in sorted(os.listdir(ddir)):
            if not fn.endswith(".bvh"):
                continue
            bvh = os.path.join(ddir, fn)
            lab = bvh[:-4] + ".json"
            if not os.path.exists(lab):
                raise FileNotFoundError(f"label file missing for {bvh}: {lab}")
            with open(lab) as f:
                try:
                    j = json.load(f)
                    c, s = contents[int(j["content"])], styles[int(j["style"])]
                except (ValueError, KeyError, IndexError) as e:
                    raise ValueError(f"{lab}: bad label json ({e})") from None
            items.append((bvh, c, s))
    if not found:
        raise FileNotFoundError(f"{src}: neither of {DATASET_DIRS} found")
    return items


def windows(n_frames: int, max_rows: int, stride: int) -> List[int]:
    """Window starts (in frames) for a clip of n_frames poses -> windows of max_rows + 1 poses."""
    w = max_rows + 1
    if n_frames <= w:
        return [0]
    starts = list(range(0, n_frames - w + 1, stride))
    if starts[-1] + w < n_frames:
        starts.append(n_frames - w)
    return starts


def process_file(args) -> Dict:
    """Worker: one BVH -> list of clip records (features + labels) or a skip reason."""
    bvh, content, style = args
    skel = load_skeleton()
    max_rows, min_rows = skel.d["max_frames"], skel.d["min_frames"]
    mirror_labels = skel.d["mirror"]["labels"]
    stem = os.path.splitext(os.path.basename(bvh))[0]
    try:
        pos, rots, offs = load_bvh_motion(bvh, skel)
    except Exception as e:  # report, do not kill the build
        return {"source": stem, "skipped": f"{type(e).__name__}: {e}"}
    n_rows = pos.shape[0] - 1
    if n_rows < min_rows:
        return {"source": stem, "skipped": f"too short: {n_rows} rows < {min_rows}", "rows": n_rows}
    off_dev = float(np.abs(offs[1:] - skel.offsets[1:]).max())
    clips = []
    for mirrored in (False, True):
        if mirrored:
            p, r = mirror_motion(pos, rots, skel)
            c = mirror_labels.get(content, content)
        else:
            p, r, c = pos, rots, content
        caps = captions_for(c, style)
        for s in windows(pos.shape[0], max_rows, WINDOW_STRIDE):
            seg_p, seg_r = p[s:s + max_rows + 1], r[s:s + max_rows + 1]
            F = motion_to_features(seg_p, seg_r, skel)
            clips.append({"features": F, "content": c, "style": style, "mirrored": mirrored,
                          "window_start": s, "source": stem, "captions": caps})
    return {"source": stem, "clips": clips, "rows": n_rows, "offset_dev": off_dev}


def group_std(std: np.ndarray, skel) -> np.ndarray:
    out = std.copy()
    for name, a, b in skel.group_list:
        out[a:b] = std[a:b].mean()
    return np.maximum(out, 1e-3)


def build(src: str, out: str, workers: int = 2, limit: Optional[int] = None) -> dict:
    t0 = time.time()
    skel = load_skeleton()
    items = list_sources(src)
    if limit:
        items = items[:limit]
    print(f"[build] {len(items)} BVH files from {src}, {workers} processes", flush=True)
    results = []
    if workers > 1:
        with mp.Pool(min(workers, 2)) as pool:
            for i, r in enumerate(pool.imap(process_file, items, chunksize=8)):
                results.append(r)
                if (i + 1) % 250 == 0 or i + 1 == len(items):
                    print(f"[build] {i + 1}/{len(items)} files  {time.time() - t0:.1f}s", flush=True)
    else:
        for i, it in enumerate(items):
            results.append(process_file(it))
            if (i + 1) % 250 == 0 or i + 1 == len(items):
                print(f"[build] {i + 1}/{len(items)} files  {time.time() - t0:.1f}s", flush=True)

    mlab = skel.d["mirror"]["labels"]
    content_names = sorted({it[1] for it in items} | {mlab.get(it[1], it[1]) for it in items})
    style_names = sorted({it[2] for it in items})
    per_split: Dict[str, List[dict]] = {s: [] for s in SPLITS}
    skipped, offset_devs, src_rows = [], [], []
    for r in results:
        if "skipped" in r:
            skipped.append({"source": r["source"], "reason": r["skipped"]})
            continue
        offset_devs.append(r["offset_dev"])
        src_rows.append(r["rows"])
        per_split[split_of(r["source"])].extend(r["clips"])

    os.makedirs(out, exist_ok=True)
    meta = {"skeleton_version": skel.d["version"], "feature_dim": skel.feature_dim, "fps": skel.fps,
            "src": os.path.abspath(src), "n_files": len(items), "n_skipped": len(skipped), "skipped": skipped,
            "content_names": content_names, "style_names": style_names,
            "split_rule": "sha1(stem)[:8] as int % 10: 0-7 train, 8 val, 9 test",
            "window": {"max_rows": skel.d["max_frames"], "stride": WINDOW_STRIDE,
                       "min_rows": skel.d["min_frames"]},
            "max_offset_deviation_m": float(max(offset_devs)) if offset_devs else None,
            "source_rows": {"mean": float(np.mean(src_rows)), "median": float(np.median(src_rows)),
                            "min": int(np.min(src_rows)), "max": int(np.max(src_rows))} if src_rows else None,
            "splits": {}}
    for split, clips in per_split.items():
        lengths = np.array([c["features"].shape[0] for c in clips], dtype=np.int64)
        offsets = np.zeros(len(clips) + 1, dtype=np.int64)
        offsets[1:] = np.cumsum(lengths)
        feats = np.concatenate([c["features"] for c in clips], 0) if clips else \
            np.zeros((0, skel.feature_dim), np.float32)
        np.savez(os.path.join(out, f"{split}.npz"), features=feats.astype(np.float32), offsets=offsets,
                 lengths=lengths,
                 content_id=np.array([content_names.index(c["content"]) for c in clips], dtype=np.int64),
                 style_id=np.array([style_names.index(c["style"]) for c in clips], dtype=np.int64),
                 mirrored=np.array([c["mirrored"] for c in clips], dtype=bool),
                 window_start=np.array([c["window_start"] for c in clips], dtype=np.int64),
                 source=np.array([c["source"] for c in clips], dtype=str))
        with open(os.path.join(out, f"{split}.json"), "w") as f:
            json.dump([{k: c[k] for k in ("source", "content", "style", "mirrored", "window_start", "captions")}
                       for c in clips], f)
        meta["splits"][split] = {
            "clips": len(clips), "clips_unmirrored": int(sum(not c["mirrored"] for c in clips)),
            "source_files": len({c["source"] for c in clips}), "rows": int(lengths.sum()),
            "mean_length": float(lengths.mean()) if len(clips) else 0.0,
            "hours": float(lengths.sum() / skel.fps / 3600)}
        if split == "train":
            mean = feats.mean(0)
            std = group_std(feats.std(0), skel)
            np.save(os.path.join(out, "mean.npy"), mean.astype(np.float32))
            np.save(os.path.join(out, "std.npy"), std.astype(np.float32))
    meta["wall_time_s"] = round(time.time() - t0, 2)
    with open(os.path.join(out, "meta.json"), "w") as f:
        json.dump(meta, f, indent=1)
    for s in SPLITS:
        m = meta["splits"][s]
        print(f"[build] {s}: {m['clips']} clips ({m['clips_unmirrored']} unmirrored, {m['source_files']} files), "
              f"{m['rows']} rows, mean length {m['mean_length']:.1f}, {m['hours']:.2f} h", flush=True)
    print(f"[build] skipped {len(skipped)} files; wall time {meta['wall_time_s']} s -> {out}", flush=True)
    return meta


# ----------------------------------------------------------------------------------------------------------
# loading


def load_split(cache_dir: str, split: str) -> List[dict]:
    """List of clips: features [T, D] float32 (unnormalised), captions, content, style, source, mirrored."""
    npz = os.path.join(cache_dir, f"{split}.npz")
    js = os.path.join(cache_dir, f"{split}.json")
    for p in (npz, js):
        if not os.path.exists(p):
            raise FileNotFoundError(f"{p} not found: run `python -m bpc_ref.dataset build --src <data> "
                                    f"--out {cache_dir}` first")
    z = np.load(npz)
    with open(js) as f:
        recs = json.load(f)
    feats, off = z["features"], z["offsets"]
    if len(recs) != len(off) - 1:
        raise ValueError(f"{cache_dir}: {split}.npz and {split}.json disagree ({len(off) - 1} vs {len(recs)})")
    out = []
    for i, r in enumerate(recs):
        d = dict(r)
        d["features"] = feats[off[i]:off[i + 1]]
        out.append(d)
    return out


def load_stats(cache_dir: str):
    return np.load(os.path.join(cache_dir, "mean.npy")), np.load(os.path.join(cache_dir, "std.npy"))


def joint_positions_from_features(feat_unnormalised, skel=None):
    """Global joint positions [..., T, 21, 3] from unnormalised features (recover_from_ric)."""
    return recover_from_ric(feat_unnormalised, skel)


try:
    import torch
    from torch.utils.data import Dataset as _TorchDataset
except ImportError:  # pragma: no cover
    torch = None
    _TorchDataset = object


class MotionDataset(_TorchDataset):
    """Normalised clips with one random caption each.

    Items: dict(features [T, D] float32 tensor (normalised), length, caption, content, style, index).
    ``max_len`` crops longer clips at a random start (train) ; ``include_mirrored=False`` drops mirrored copies.
    """

    def __init__(self, cache_dir: str, split: str, max_len: Optional[int] = None, include_mirrored: bool = True,
                 normalise: bool = True, random_crop: bool = True, seed: int = 0):
        self.clips = [c for c in load_split(cache_dir, split) if include_mirrored or not c["mirrored"]]
        self.mean, self.std = load_stats(cache_dir)
        self.normalise = normalise
        self.max_len = max_len
        self.random_crop = random_crop
        self.rng = random.Random(seed)

    def __len__(self):
        return len(self.clips)

    def __getitem__(self, i):
        c = self.clips[i]
        f = c["features"]
        if self.max_len and f.shape[0] > self.max_len:
            s = self.rng.randrange(f.shape[0] - self.max_len + 1) if self.random_crop else 0
            f = f[s:s + self.max_len]
        if self.normalise:
            f = (f - self.mean) / self.std
        return {"features": torch.from_numpy(np.ascontiguousarray(f, dtype=np.float32)), "length": f.shape[0],
                "caption": self.rng.choice(c["captions"]), "content": c["content"], "style": c["style"],
                "index": i}


def collate(batch: List[dict]) -> dict:
    """Pad to the longest clip: features [B, T, D], lengths [B], mask [B, T] (True = valid frame),
    padding_mask [B, T] (True = padded, the key-padding convention of bpc attention), captions list[str]."""
    B = len(batch)
    T = max(b["length"] for b in batch)
    D = batch[0]["features"].shape[1]
    x = torch.zeros(B, T, D)
    lengths = torch.tensor([b["length"] for b in batch], dtype=torch.long)
    for k, b in enumerate(batch):
        x[k, :b["length"]] = b["features"]
    mask = torch.arange(T)[None] < lengths[:, None]
    return {"features": x, "lengths": lengths, "mask": mask, "padding_mask": ~mask,
            "captions": [b["caption"] for b in batch], "content": [b["content"] for b in batch],
            "style": [b["style"] for b in batch], "index": torch.tensor([b["index"] for b in batch])}


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m bpc_ref.dataset")
    sub = ap.add_subparsers(dest="cmd", required=True)
    b = sub.add_parser("build", help="process the BVH files into cache/motion")
    b.add_argument("--src", default=os.environ.get("BPC_DATA"),
                   help="directory holding Bandai-Namco-Research-Motiondataset-{1,2} (or env BPC_DATA)")
    b.add_argument("--out", default=os.path.join(REPO_ROOT, "cache", "motion"))
    b.add_argument("--workers", type=int, default=2)
    b.add_argument("--limit", type=int, default=None, help="process only the first N files (debugging)")
    a = ap.parse_args(argv)
    if a.cmd == "build":
        if not a.src:
            ap.error("--src is required (or set BPC_DATA)")
        try:
            import torch as _t
            _t.set_num_threads(1)
        except ImportError:
            pass
        try:
            build(a.src, a.out, a.workers, a.limit)
        except FileNotFoundError as e:
            print(f"error: {e}", file=sys.stderr)
            sys.exit(2)


if __name__ == "__main__":
    main()
