"""Text-to-motion metrics of the T2M protocol (Guo et al. 2022, as used by MLD / MotionLCM and the paper's
Tables 1-3), as pure functions on numpy embedding arrays, plus the repeat-20 aggregation.

Embeddings come from `bpc_ref.evaluator` (text and motion encoders in one space). All distances are Euclidean.

    fid(real, gen)                         Frechet distance of two Gaussian fits (numpy eigh sqrtm, no scipy)
    r_precision(text, motion, top_k=3)     groups of 32 pairs; for each text, rank the 32 motions
    mm_dist(text, motion)                  mean distance of the true pairs
    diversity(motion, times=300)           mean distance of 300 random pairs
    multimodality(groups, times=10)        [n_texts, n_gen, D]: mean distance of 10 random pairs per text
    repeat(fn, times=20)                   mean and 1.96 std / sqrt(times)  (the "+-" of the tables)

The driver that embeds motions and texts (`evaluate`) lives in `bpc_ref.evaluator`; `run_protocol` here does
the repetitions on precomputed embeddings.
"""
from __future__ import annotations

from typing import Callable, Dict, Optional, Sequence

import numpy as np

R_PRECISION_GROUP = 32
DIVERSITY_TIMES = 300
MM_TIMES = 10
REPEAT_TIMES = 20


def _f64(x) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64)
    if a.ndim != 2:
        raise ValueError(f"expected a [N, D] embedding array, got shape {a.shape}")
    return a


def euclidean_distance_matrix(a, b) -> np.ndarray:
    """[N1, D], [N2, D] -> [N1, N2] Euclidean distances (clamped at 0 before the sqrt)."""
    a, b = _f64(a), _f64(b)
    if a.shape[1] != b.shape[1]:
        raise ValueError(f"embedding sizes differ: {a.shape[1]} vs {b.shape[1]}")
    d2 = (a * a).sum(1)[:, None] + (b * b).sum(1)[None, :] - 2.0 * a @ b.T
    return np.sqrt(np.maximum(d2, 0.0))


# ----------------------------------------------------------------------------------------------------------
# FID


def _sym_sqrt(S: np.ndarray) -> np.ndarray:
    w, V = np.linalg.eigh((S + S.T) * 0.5)
    return (V * np.sqrt(np.maximum(w, 0.0))) @ V.T


def gaussian_stats(x) -> tuple:
    x = _f64(x)
    if x.shape[0] < 2:
        raise ValueError("FID needs at least 2 embeddings per set")
    return x.mean(0), np.cov(x, rowvar=False)


def frechet_distance(mu1, s1, mu2, s2) -> float:
    """||mu1-mu2||^2 + tr(S1 + S2 - 2 (S1 S2)^{1/2}); tr (S1 S2)^{1/2} = tr (S1^{1/2} S2 S1^{1/2})^{1/2}
    (both PSD), computed with symmetric eigendecompositions only."""
    mu1, mu2 = np.asarray(mu1, np.float64), np.asarray(mu2, np.float64)
    s1, s2 = np.atleast_2d(s1).astype(np.float64), np.atleast_2d(s2).astype(np.float64)
    r1 = _sym_sqrt(s1)
    M = r1 @ s2 @ r1
    w = np.linalg.eigvalsh((M + M.T) * 0.5)
    tr_covmean = np.sqrt(np.maximum(w, 0.0)).sum()
    d = mu1 - mu2
    return float(max(d @ d + np.trace(s1) + np.trace(s2) - 2.0 * tr_covmean, 0.0))


def fid(real, gen) -> float:
    """FID between two embedding sets [N1, D], [N2, D]."""
    return frechet_distance(*gaussian_stats(real), *gaussian_stats(gen))


# ----------------------------------------------------------------------------------------------------------
# matching


def r_precision(text, motion, top_k: int = 3, group: int = R_PRECISION_GROUP,
                rng: Optional[np.random.Generator] = None, query: str = "text") -> np.ndarray:
    """R-precision top-1..top_k: pairs (text[i], motion[i]) are shuffled (if rng) and cut into groups of
    `group` (a last incomplete group is dropped, as the T2M loaders do with drop_last); inside a group the
    query side ranks the other side's `group` items by distance, and a hit at rank <= k counts for top-k.

    query="text" (T2M code: `calculate_R_precision(text_emb, motion_emb)`, each text ranks 32 motions) or
    "motion" (each motion ranks 32 texts: "one true text among 32"). Ties are broken by position.
    Returns [top_k] fractions."""
    text, motion = _f64(text), _f64(motion)
    n = text.shape[0]
    if motion.shape[0] != n:
        raise ValueError(f"{n} texts vs {motion.shape[0]} motions")
    if n < group:
        raise ValueError(f"R-precision needs at least {group} pairs, got {n}")
    idx = rng.permutation(n) if rng is not None else np.arange(n)
    hits = np.zeros(top_k)
    count = 0
    for g in range(n // group):
        sel = idx[g * group:(g + 1) * group]
        q, k = (text[sel], motion[sel]) if query == "text" else (motion[sel], text[sel])
        d = euclidean_distance_matrix(q, k)
        true = d[np.arange(group), np.arange(group)]
        # rank of the true item = number of strictly closer items (+ ties before it, stable order)
        closer = (d < true[:, None]).sum(1) + ((d == true[:, None]) &
                                               (np.arange(group)[None] < np.arange(group)[:, None])).sum(1)
        for k_ in range(top_k):
            hits[k_] += (closer <= k_).sum()
        count += group
    return hits / count


def mm_dist(text, motion) -> float:
    """Mean Euclidean distance of the true (text[i], motion[i]) pairs (the 'matching score')."""
    text, motion = _f64(text), _f64(motion)
    if text.shape != motion.shape:
        raise ValueError(f"shapes differ: {text.shape} vs {motion.shape}")
    return float(np.linalg.norm(text - motion, axis=1).mean())


def diversity(motion, times: int = DIVERSITY_TIMES, rng: Optional[np.random.Generator] = None) -> float:
    """Mean distance of `times` random pairs (two index draws without replacement, as T2M). With fewer than
    `times` embeddings the draw size is N (documented deviation; T2M asserts N > times)."""
    motion = _f64(motion)
    rng = rng or np.random.default_rng(0)
    n = motion.shape[0]
    if n < 2:
        raise ValueError("diversity needs at least 2 embeddings")
    t = min(times, n)
    a = rng.choice(n, t, replace=False)
    b = rng.choice(n, t, replace=False)
    return float(np.linalg.norm(motion[a] - motion[b], axis=1).mean())


def multimodality(groups, times: int = MM_TIMES, rng: Optional[np.random.Generator] = None) -> float:
    """groups [n_texts, n_gen, D] (n_gen generations of each text): per text `times` random pairs of its
    generations (two index draws without replacement, as T2M), mean distance over all."""
    g = np.asarray(groups, dtype=np.float64)
    if g.ndim != 3 or g.shape[1] < 2:
        raise ValueError(f"multimodality needs [n_texts, n_gen >= 2, D], got shape {g.shape}")
    rng = rng or np.random.default_rng(0)
    t = min(times, g.shape[1])
    a = rng.choice(g.shape[1], t, replace=False)
    b = rng.choice(g.shape[1], t, replace=False)
    return float(np.linalg.norm(g[:, a] - g[:, b], axis=-1).mean())


# ----------------------------------------------------------------------------------------------------------
# repetitions


def mean_ci(values: Sequence[float]) -> tuple:
    """(mean, 1.96 * std / sqrt(n)) with the population std (np.std, as the T2M scripts)."""
    v = np.asarray(values, dtype=np.float64)
    return float(v.mean()), float(1.96 * v.std() / np.sqrt(len(v)))


def repeat(fn: Callable[[int], Dict[str, float]], times: int = REPEAT_TIMES) -> Dict[str, tuple]:
    """Call fn(r) for r in range(times) (each returns {metric: value}) -> {metric: (mean, ci95)}."""
    runs = [fn(r) for r in range(times)]
    return {k: mean_ci([x[k] for x in runs]) for k in runs[0]}


def run_protocol(text_emb_fn: Callable[[int], np.ndarray], motion_emb_fn: Callable[[int], np.ndarray],
                 real_emb: np.ndarray, times: int = REPEAT_TIMES, seed: int = 0,
                 mm_fn: Optional[Callable[[int], np.ndarray]] = None,
                 fid_real_fn: Optional[Callable[[int], tuple]] = None,
                 query: str = "text") -> Dict[str, tuple]:
    """The repeat-`times` protocol on embeddings.

    text_emb_fn(r), motion_emb_fn(r): the [N, D] pairs of repetition r (e.g. a new caption draw and a new set
    of generations); real_emb: real test motions for FID (ignored when fid_real_fn gives (a, b) sets to compare
    instead, e.g. two halves of the real set); mm_fn(r): [n_texts, n_gen, D] for MultiModality (optional).
    Each repetition shuffles the R-precision groups and redraws the Diversity / MultiModality pairs."""
    def one(r):
        rng = np.random.default_rng(seed + 1000 * r)
        t, m = text_emb_fn(r), motion_emb_fn(r)
        rp = r_precision(t, m, 3, rng=rng, query=query)
        out = {"r_precision_top1": rp[0], "r_precision_top2": rp[1], "r_precision_top3": rp[2]}
        if fid_real_fn is not None:
            a, b = fid_real_fn(r)
            out["fid"] = fid(a, b)
        else:
            out["fid"] = fid(real_emb, m)
        out["mm_dist"] = mm_dist(t, m)
        out["diversity"] = diversity(m, rng=rng)
        if mm_fn is not None:
            out["multimodality"] = multimodality(mm_fn(r), rng=rng)
        return out
    return repeat(one, times)


def format_row(name: str, res: Dict[str, tuple]) -> str:
    """One markdown table row: name | top1 | top2 | top3 | FID | MM Dist | Diversity | MModality."""
    keys = ["r_precision_top1", "r_precision_top2", "r_precision_top3", "fid", "mm_dist", "diversity",
            "multimodality"]
    cells = [f"{res[k][0]:.3f} ± {res[k][1]:.3f}" if k in res else "-" for k in keys]
    return "| " + " | ".join([name] + cells) + " |"


# ----------------------------------------------------------------------------------------------------------
# driver: motions (features) + texts -> the protocol table row


def evaluate(motions: Sequence[np.ndarray], texts: Sequence[str], evaluator=None,
             real_motions: Optional[Sequence[np.ndarray]] = None, repeats: Optional[Sequence[int]] = None,
             mm: Optional[Sequence[bool]] = None, text_ids: Optional[Sequence[str]] = None,
             times: int = REPEAT_TIMES, seed: int = 0, query: str = "text") -> Dict[str, tuple]:
    """Protocol metrics of generated motions.

    motions: [T, 257] unnormalised feature arrays; texts: their captions (same length).
    evaluator: a `bpc_ref.evaluator.Evaluator` or a weights directory (default data/evaluator).
    real_motions: real reference set for FID (required).
    repeats[i]: repetition index of motion i (several values -> repetition r uses repeat r % n);
    mm[i]: True for the MultiModality set (grouped by text_ids[i]; these are left out of the main set).
    Returns {metric: (mean, ci95)} over `times` repetitions."""
    from . import evaluator as E   # lazy: keeps the metric functions free of torch
    if hasattr(evaluator, "embed_motions"):      # an Evaluator (duck-typed: `python -m` runs it as __main__)
        ev = evaluator
    else:
        ev = E.load_evaluator(evaluator) if evaluator else E.load_evaluator()
    n = len(motions)
    if len(texts) != n:
        raise ValueError(f"{n} motions vs {len(texts)} texts")
    if real_motions is None or len(real_motions) < 2:
        raise ValueError("evaluate needs the real reference motions for FID")
    repeats = np.asarray(repeats if repeats is not None else np.zeros(n), dtype=np.int64)
    mm = np.asarray(mm if mm is not None else np.zeros(n, bool), dtype=bool)
    text_ids = list(text_ids) if text_ids is not None else [str(i) for i in range(n)]
    m_emb = ev.embed_motions(list(motions))
    t_emb = ev.embed_texts(list(texts))
    real = ev.embed_motions(list(real_motions))
    main = ~mm
    reps = sorted(set(repeats[main].tolist()))
    if not reps:
        raise ValueError("no main-set motions (all records are flagged mm)")
    sets = [np.where(main & (repeats == r))[0] for r in reps]
    mm_groups = None
    if mm.any():
        groups: Dict[str, list] = {}
        for i in np.where(mm)[0]:
            groups.setdefault(text_ids[i], []).append(i)
        k = min(len(g) for g in groups.values())
        if k < 2:
            raise ValueError("every MultiModality text_id needs >= 2 generations")
        mm_groups = np.stack([m_emb[g[:k]] for g in groups.values()])
    return run_protocol(lambda r: t_emb[sets[r % len(sets)]], lambda r: m_emb[sets[r % len(sets)]], real,
                        times, seed, mm_fn=(lambda r: mm_groups) if mm_groups is not None else None,
                        query=query)
