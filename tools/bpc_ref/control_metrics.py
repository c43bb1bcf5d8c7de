"""Model-free control-response measures (paper Fig. 3: effective ratio X'/X of an edited generation
relative to the unedited one, per body part).

A motion is either features [T, 257] (unnormalised, the cache layout; velocities are read from the
`local_vel` group) or global joint positions [T, 21, 3] (e.g. `bpc_ref.features.recover_from_ric(features)`;
velocities are recomputed exactly as `local_vel`: `Ry(psi[t+1])^T (p[t+1] - p[t])`, psi = the facing
heading). Both give [T-1, 21, 3] velocities in the heading ("root") frame, converted to m/s.

    joint_velocities(motion, relative_to_root=False)   [T-1, 21, 3] m/s
    amplitude(motion, part)                            RMS joint speed of the part (m/s)
    dominant_frequency(motion, part)                   Hz, peak of the part's velocity spectrum
    response_ratio(edited, reference, part, measure)   measure(edited) / measure(reference)
    locality(edited, reference, part)                  unedited parts' velocity change / edited part's change
    aggregate_response(records)                        Fig. 3 curve: per case mean, then mean/std over cases

`part` is any name `Skeleton.part` accepts: left_up, right_up, left_low, right_low, trunk, the aliases
left_arm/right_arm/left_leg/right_leg, the groups arms/legs/all.

Note: `local_vel` is the world velocity expressed in the heading frame, so it contains the root translation
(a walking character's arms move at walking speed). `relative_to_root=True` subtracts the Hips velocity
(velocity relative to the pelvis position, still in the heading frame); use it for amplitude measures on
locomotion, where the translation would otherwise dilute the ratio towards 1. The frequency measure removes
a linear trend per channel, so a constant translation does not affect it.
"""
from __future__ import annotations

from collections import defaultdict
from typing import Dict, Iterable, List, Optional

import numpy as np

from .features import heading, rot_y
from .skeleton import load_skeleton


def _skel(skel):
    return skel or load_skeleton()


def joint_velocities(motion, skel=None, relative_to_root: bool = False) -> np.ndarray:
    """features [T, D] or positions [T, J, 3] -> velocities [T-1, J, 3] in m/s (heading frame)."""
    skel = _skel(skel)
    a = np.asarray(motion, dtype=np.float64)
    J = skel.n_joints
    if a.ndim == 2 and a.shape[1] == skel.feature_dim:
        v = a[:, skel.groups["local_vel"]].reshape(a.shape[0], J, 3)
        # row t holds the velocity from frame t to t+1 (T rows <- T+1 frames); every row is valid
    elif a.ndim == 3 and a.shape[1:] == (J, 3):
        if a.shape[0] < 2:
            raise ValueError("need at least 2 frames of positions")
        psi = heading(a, skel)
        Hinv = np.swapaxes(rot_y(psi), -1, -2)
        v = np.einsum("tab,tjb->tja", Hinv[1:], a[1:] - a[:-1])
    else:
        raise ValueError(f"expected features [T, {skel.feature_dim}] or positions [T, {J}, 3], got {a.shape}")
    v = v * skel.fps
    if relative_to_root:
        v = v - v[:, :1]
    return v


def _part_vel(motion, part: str, skel, relative_to_root: bool) -> np.ndarray:
    skel = _skel(skel)
    return joint_velocities(motion, skel, relative_to_root)[:, skel.part(part)]


def amplitude(motion, part: str, skel=None, relative_to_root: bool = False) -> float:
    """RMS over frames and the part's joints of the joint speed |v| (m/s)."""
    v = _part_vel(motion, part, skel, relative_to_root)
    return float(np.sqrt((v ** 2).sum(-1).mean()))


def velocity_spectrum(motion, part: str, skel=None, relative_to_root: bool = False,
                      n_fft: Optional[int] = None):
    """(freqs [F] Hz, power [F]): per channel (joint x axis) linear detrend, Hann window, zero-padded rfft;
    power summed over channels."""
    skel = _skel(skel)
    v = _part_vel(motion, part, skel, relative_to_root)
    T = v.shape[0]
    if T < 4:
        raise ValueError(f"need at least 4 velocity frames, got {T}")
    x = v.reshape(T, -1)
    t = np.arange(T, dtype=np.float64)
    A = np.stack([np.ones(T), t - t.mean()], 1)
    coef, *_ = np.linalg.lstsq(A, x, rcond=None)
    x = (x - A @ coef) * np.hanning(T)[:, None]
    n_fft = n_fft or max(1024, 1 << int(np.ceil(np.log2(8 * T))))
    P = (np.abs(np.fft.rfft(x, n=n_fft, axis=0)) ** 2).sum(1)
    return np.fft.rfftfreq(n_fft, 1.0 / skel.fps), P


def dominant_frequency(motion, part: str, skel=None, relative_to_root: bool = False,
                       f_min: Optional[float] = None, f_max: Optional[float] = None) -> float:
    """Peak of the part's velocity power spectrum in Hz, DC excluded (frequencies below f_min, default one
    cycle per clip = fps / T), refined by parabolic interpolation of log power around the peak bin.
    Returns nan for a motionless part."""
    skel = _skel(skel)
    f, P = velocity_spectrum(motion, part, skel, relative_to_root)
    T = len(joint_velocities(motion, skel))
    f_min = skel.fps / T if f_min is None else f_min
    f_max = skel.fps / 2 if f_max is None else f_max
    ok = np.where((f >= f_min) & (f <= f_max))[0]
    if len(ok) == 0 or P[ok].max() <= 1e-20:
        return float("nan")
    k = ok[np.argmax(P[ok])]
    if 0 < k < len(P) - 1 and P[k - 1] > 0 and P[k + 1] > 0:
        a, b, c = np.log(P[k - 1]), np.log(P[k]), np.log(P[k + 1])
        den = a - 2 * b + c
        delta = 0.5 * (a - c) / den if den < 0 else 0.0
    else:
        delta = 0.0
    return float((k + np.clip(delta, -0.5, 0.5)) * (f[1] - f[0]))


def phase_advance_hz(A, S, fps: float) -> float:
    """Mean phase advance rate (Hz) of one part's phase, A and S [T, K]: for its strongest channel (largest
    mean A), |angle(sum_t z[t+1] conj z[t])| / (2 pi) * fps with z = A exp(2 pi i S) (amplitude-weighted, so
    frames where the part hardly moves count little)."""
    A, S = np.asarray(A, dtype=np.float64), np.asarray(S, dtype=np.float64)
    k = int(np.argmax(A.mean(0)))
    z = A[:, k] * np.exp(2j * np.pi * S[:, k])
    return float(abs(np.angle(np.sum(z[1:] * np.conj(z[:-1])))) / (2 * np.pi) * fps)


MEASURES = {"amplitude": amplitude, "frequency": dominant_frequency}


def response_ratio(edited, reference, part: str, measure: str = "amplitude", skel=None,
                   relative_to_root: bool = False) -> float:
    """Effective ratio X'/X of Fig. 3: measure(edited) / measure(reference) for one body part."""
    if measure not in MEASURES:
        raise KeyError(f"unknown measure {measure!r} (known: {sorted(MEASURES)})")
    fn = MEASURES[measure]
    x = fn(reference, part, skel, relative_to_root)
    y = fn(edited, part, skel, relative_to_root)
    return float(y / x) if x and np.isfinite(x) else float("nan")


def unedited_parts(part: str, skel=None) -> List[str]:
    """The five body parts that share no joint with `part`."""
    skel = _skel(skel)
    edited = set(skel.part(part))
    return [p for p, js in skel.body_parts.items() if not edited & set(js)]


def part_changes(edited, reference, skel=None, relative_to_root: bool = False) -> Dict[str, float]:
    """Per body part: RMS over frames and joints of |v_edited - v_reference| (m/s); the longer motion is cut
    to the shorter one's length."""
    skel = _skel(skel)
    ve = joint_velocities(edited, skel, relative_to_root)
    vr = joint_velocities(reference, skel, relative_to_root)
    T = min(len(ve), len(vr))
    d = ((ve[:T] - vr[:T]) ** 2).sum(-1)            # [T, J]
    return {p: float(np.sqrt(d[:, js].mean())) for p, js in skel.body_parts.items()}


def locality(edited, reference, part: str, skel=None, relative_to_root: bool = False) -> float:
    """Mean over the unedited parts of their velocity change, divided by the edited part's velocity change
    (0 = perfectly local edit; ~1 = the whole body changed as much as the edited part). nan when `part`
    covers every body part or the edited part did not change."""
    skel = _skel(skel)
    others = unedited_parts(part, skel)
    ve = joint_velocities(edited, skel, relative_to_root)
    vr = joint_velocities(reference, skel, relative_to_root)
    T = min(len(ve), len(vr))
    d = ((ve[:T] - vr[:T]) ** 2).sum(-1)
    own = float(np.sqrt(d[:, skel.part(part)].mean()))
    if not others or own <= 0:
        return float("nan")
    return float(np.mean([np.sqrt(d[:, skel.body_parts[p]].mean()) for p in others]) / own)


def aggregate_response(records: Iterable[dict]) -> Dict[float, dict]:
    """Fig. 3 aggregation. records: {"case": id, "scale": x, "ratio": X'/X} (several samples per case).
    Per (scale, case) the samples are averaged; per scale the mean and std over cases are returned:
    {scale: {"mean", "std", "n_cases", "n_samples"}} (nan ratios are skipped)."""
    per = defaultdict(lambda: defaultdict(list))
    for r in records:
        if np.isfinite(r["ratio"]):
            per[float(r["scale"])][r["case"]].append(float(r["ratio"]))
    out = {}
    for s in sorted(per):
        means = np.array([np.mean(v) for v in per[s].values()])
        out[s] = {"mean": float(means.mean()), "std": float(means.std()), "n_cases": int(len(means)),
                  "n_samples": int(sum(len(v) for v in per[s].values()))}
    return out
