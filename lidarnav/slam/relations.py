"""Ground-truth relations of Kuemmerle et al. (2009), "On measuring the accuracy of SLAM algorithms", and their metric.

A ``.relations`` file has one relation per line, ``t1 t2 x y z roll pitch yaw``: the pose at ``t2`` expressed in the
frame of the pose at ``t1`` (metres, radians; only ``x``, ``y``, ``yaw`` matter in 2D). Lines starting with ``#``
(fr-clinic has a header) and blank lines are skipped. Each time is matched to the nearest scan time of the log
(``|dt| < max_dt``, 1e-4 s by default: mit-csail prints 5 decimals where its log prints 6).

Metric: for each relation ``(i, j)`` the error is ``e = rel_gt(i, j)^-1 (+) rel_est(i, j)`` (the estimate "minus" the
ground truth on SE(2)), ``rel_est(i, j) = pose_i^-1 (+) pose_j``; we report the mean and standard deviation of
``|e_xy|`` (m) and ``|e_theta|`` (deg), the means of their squares, and the same split into short-gap relations
(``t2 - t1`` below ``short_gap_s``, 2 s: consecutive scans) and long-gap ones (loop closures).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lidarnav.errors import LogFileError
from lidarnav.geometry import se2_between


@dataclass
class Relations:
    t1: np.ndarray  # (K,) file times
    t2: np.ndarray
    i: np.ndarray  # (K,) scan index of t1 in the log
    j: np.ndarray  # (K,) scan index of t2
    rel: np.ndarray  # (K, 3) ground-truth pose of j in the frame of i
    n_unmatched: int = 0  # relations dropped because a time had no scan within max_dt
    source: str = ""

    def __len__(self) -> int:
        return int(self.i.shape[0])


def _nearest(times: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    order = np.argsort(times, kind="stable")
    st = times[order]
    k = np.clip(np.searchsorted(st, t), 1, max(len(st) - 1, 1))
    lo = np.clip(k - 1, 0, len(st) - 1)
    hi = np.clip(k, 0, len(st) - 1)
    pick = np.where(np.abs(st[hi] - t) < np.abs(st[lo] - t), hi, lo)
    return order[pick], np.abs(st[pick] - t)


def read_relations(path, times=None, max_dt: float = 1e-4, strict: bool = False) -> Relations:
    """Parse a relations file; with ``times`` (the log's scan times) resolve each relation to scan indices.

    Relations whose times have no scan within ``max_dt`` are dropped (counted in ``n_unmatched``), or raise
    :class:`LogFileError` when ``strict``.
    """
    path = Path(path)
    if not path.is_file():
        raise LogFileError(path, 0, "file not found")
    rows, linenos = [], []
    with open(path, encoding="ascii", errors="replace") as f:
        for lineno, line in enumerate(f, 1):
            s = line.strip()
            if not s or s[0] == "#":
                continue
            tok = s.split()
            if len(tok) != 8:
                raise LogFileError(path, lineno, f"expected 8 fields 't1 t2 x y z roll pitch yaw', got {len(tok)}")
            try:
                v = [float(x) for x in tok]
            except ValueError as e:
                raise LogFileError(path, lineno, f"not a number: {e}") from e
            if not all(math.isfinite(x) for x in v):
                raise LogFileError(path, lineno, "non-finite value")
            rows.append((v[0], v[1], v[2], v[3], v[7]))
            linenos.append(lineno)
    if not rows:
        raise LogFileError(path, 0, "no relations in the file")
    a = np.array(rows, dtype=np.float64)
    t1, t2, rel = a[:, 0], a[:, 1], a[:, 2:5]
    if times is None:
        k = len(a)
        return Relations(t1, t2, np.full(k, -1), np.full(k, -1), rel, 0, str(path))
    times = np.asarray(times, dtype=np.float64)
    if times.size == 0:
        raise LogFileError(path, 0, "the log has no scans to match the relations to")
    i, d1 = _nearest(times, t1)
    j, d2 = _nearest(times, t2)
    ok = (d1 < max_dt) & (d2 < max_dt)
    if strict and not ok.all():
        bad = int(np.flatnonzero(~ok)[0])
        raise LogFileError(path, linenos[bad], f"no scan within {max_dt} s of t1={t1[bad]:.6f} / t2={t2[bad]:.6f}")
    return Relations(t1[ok], t2[ok], i[ok], j[ok], rel[ok], int((~ok).sum()), str(path))


def relation_errors(poses, rels: Relations) -> np.ndarray:
    """(K, 2) absolute errors ``|e_xy|`` (m) and ``|e_theta|`` (rad) of every relation for (N, 3) poses."""
    poses = np.asarray(poses, dtype=np.float64)
    est = se2_between(poses[rels.i], poses[rels.j])
    e = se2_between(rels.rel, est)
    return np.stack([np.hypot(e[:, 0], e[:, 1]), np.abs(e[:, 2])], axis=1)


def _stats(err: np.ndarray) -> dict:
    if err.shape[0] == 0:
        nan = float("nan")
        return {"relations": 0, "trans_mean_m": nan, "trans_std_m": nan, "rot_mean_deg": nan, "rot_std_deg": nan,
                "trans_sq_mean_m2": nan, "rot_sq_mean_deg2": nan}
    et, er = err[:, 0], np.degrees(err[:, 1])
    return {
        "relations": int(err.shape[0]),
        "trans_mean_m": float(et.mean()),
        "trans_std_m": float(et.std()),
        "rot_mean_deg": float(er.mean()),
        "rot_std_deg": float(er.std()),
        "trans_sq_mean_m2": float((et**2).mean()),
        "rot_sq_mean_deg2": float((er**2).mean()),
    }


def evaluate_relations(poses, rels: Relations, short_gap_s: float = 2.0) -> dict:
    """The Kuemmerle metric over all relations plus the short-gap / long-gap split (see the module doc)."""
    err = relation_errors(poses, rels)
    out = _stats(err)
    short = np.abs(rels.t2 - rels.t1) < short_gap_s
    out["short_gap"] = _stats(err[short])
    out["long_gap"] = _stats(err[~short])
    out["unmatched_relations"] = rels.n_unmatched
    return out
