"""Frontier and obstacle detection of the robot's own map against the true world (paper 001 Table 1, issue 20).

Paper 001 reports frontier detection 97.26 % and obstacle detection 97.96 % without saying what was counted. Here
both are precision, recall and F1 of map cells, the detector being the robot's own map (the obstacle layer of
:class:`~lidarnav.navigation.costmap_layers.SensedMap`, built from its noisy scans at its *estimated* poses,
through the realism layer) and the ground truth what a perfect robot would know after the same drive:

- **truth map** (:func:`truth_map`): the same SensedMap rules (marking, ray-traced clearing, unknown tracking) fed
  with noise-free planar scans cast in the true world from the *true* sensor pose of every recorded step of the
  drive — the cells that were observable, and what they held. The true scene enters only here, to judge.
- **obstacles**: occupied cells. A detected obstacle cell is a hit when a true one lies within ``tolerance`` (m);
  a true one is found when a detected one lies within ``tolerance`` — the tolerance-matched boundary F-measure of
  edge detection benchmarks (a wall drawn one cell off is not a miss and a false alarm at once).
- **frontiers** (:func:`frontier_mask`): known free cells with an unknown 4-neighbour, in 8-connected segments of
  at least ``min_frontier_cells`` cells (what a frontier explorer would drive to), scored the same way; unknown
  structures narrower than ``min_unknown_width`` cells (pockets between a scan's beams) border no frontier.

Only the planar layer is judged (the robot's 2D scan at ``lidar_height``; the 3D voxel layer has no planar truth).
:func:`evaluate_episode` drives one generated episode with the classic navigator (A* + DWA on the map it builds,
scan-matching pose, realism on) and scores the map it ended with; ``lidarnav eval detection`` runs many.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from lidarnav.errors import ConfigError
from lidarnav.world.edt import distance_to

__all__ = ["DetectionConfig", "LocalDetectionRecorder", "evaluate", "evaluate_episode", "frontier_mask", "planar_layer",
           "prf", "record_local_detection", "score_maps", "truth_map"]

PRF = ("precision", "recall", "f1")


@dataclass(frozen=True)
class DetectionConfig:
    tolerance: float = 0.10  # m: matching distance between a detected and a true cell
    min_frontier_cells: int = 3  # frontier segments shorter than this are not frontiers (on both sides)
    # unknown structures narrower than this (cells) are pockets between beams, not unexplored space (both sides):
    # the noise-free truth, cast from exact poses along a straight drive, leaves 1-2-cell stripes between its beams
    # that the robot's slightly varying estimated poses fill (session 20: 306 such pockets in one street prefix)
    min_unknown_width: int = 3
    truth_every: int = 1  # cast a truth scan at every n-th recorded step (1: all)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.tolerance) and self.tolerance >= 0):
            raise ConfigError(f"DetectionConfig.tolerance must be a finite number >= 0, got {self.tolerance!r}")
        if not (self.min_frontier_cells >= 1 and self.truth_every >= 1 and self.min_unknown_width >= 1):
            raise ConfigError("DetectionConfig: min_frontier_cells, truth_every and min_unknown_width must be >= 1")


def frontier_mask(obstacles: np.ndarray, unknown: np.ndarray, min_cells: int = 1, min_unknown_width: int = 1
                  ) -> np.ndarray:
    """(H, W) bool: known free cells with an unknown 4-neighbour, in 8-connected segments of >= ``min_cells``.
    ``min_unknown_width`` (cells): unknown structures narrower than this (a binary opening with a square of that
    side removes them) are pockets between the beams of a scan, not unexplored space, and border no frontier."""
    obstacles = np.asarray(obstacles, bool)
    unknown = np.asarray(unknown, bool)
    if obstacles.shape != unknown.shape:
        raise ConfigError(f"frontier_mask: obstacles {obstacles.shape} and unknown {unknown.shape} differ in shape")
    from lidarnav.planning.idle import keep_segments, unknown_rim

    rim_of = unknown
    if int(min_unknown_width) > 1:
        w = int(min_unknown_width)
        rim_of = ndimage.binary_opening(unknown, structure=np.ones((w, w), bool))
    return keep_segments(unknown_rim(~obstacles & ~unknown, rim_of), min_cells)


def prf(detected: np.ndarray, truth: np.ndarray, resolution: float, tolerance: float) -> dict:
    """Tolerance-matched precision / recall / F1 of two cell masks on one lattice. With no detected cells the
    precision is undefined (None), with no true cells the recall; F1 then is None too, unless both are empty
    (nothing to find and nothing claimed: 1.0)."""
    detected = np.asarray(detected, bool)
    truth = np.asarray(truth, bool)
    if detected.shape != truth.shape:
        raise ConfigError(f"prf: detected {detected.shape} and truth {truth.shape} differ in shape")
    n_det, n_true = int(detected.sum()), int(truth.sum())
    out = {"detected": n_det, "true": n_true, "precision": None, "recall": None, "f1": None}
    if n_det == 0 and n_true == 0:
        out.update(precision=1.0, recall=1.0, f1=1.0)
        return out
    tol = float(tolerance) + 1e-9
    if n_det:
        d_truth = distance_to(truth, resolution) if n_true else np.full(truth.shape, np.inf)
        out["precision"] = float(np.count_nonzero(detected & (d_truth <= tol))) / n_det
    if n_true:
        d_det = distance_to(detected, resolution) if n_det else np.full(truth.shape, np.inf)
        out["recall"] = float(np.count_nonzero(truth & (d_det <= tol))) / n_true
    p, r = out["precision"], out["recall"]
    if p is None or r is None:  # nothing claimed but something to find, or only false alarms
        out["f1"] = 0.0
    else:
        out["f1"] = 0.0 if p + r == 0 else 2 * p * r / (p + r)
    return out


def truth_map(scene, trajectory: np.ndarray, lidar, sensed_config, bounds, every: int = 1):
    """A :class:`SensedMap` of noise-free scans of ``lidar``'s geometry (beams, fov, range, mount) cast in the
    true ``scene`` at the true poses ``trajectory`` (rows [t, x, y, theta, ...] as the simulator records them)."""
    from lidarnav.navigation.costmap_layers import SensedMap

    tr = np.asarray(trajectory, float)
    if tr.ndim != 2 or tr.shape[1] < 4 or len(tr) == 0:
        raise ConfigError(f"truth_map: trajectory must be (N >= 1, >= 4) rows [t, x, y, theta], got {tr.shape}")
    if not np.isfinite(tr[:, :4]).all():
        raise ConfigError("truth_map: the trajectory has non-finite poses")
    m = SensedMap(sensed_config, bounds=bounds)
    cast = _truth_caster(scene, lidar, m)
    for row in tr[::every]:
        cast(row)
    return m


def _truth_caster(scene, lidar, truth_map_):
    """``cast(row)``: one noise-free scan of ``lidar``'s geometry in the true ``scene`` at the true pose ``row``
    ([t, x, y, theta, ...]) into ``truth_map_`` — the judge's truth, never the robot's."""
    from lidarnav.robot import RobotState
    from lidarnav.sensors import packed_for
    from lidarnav.sensors.lidar import Lidar2D

    clean = Lidar2D(dataclasses.replace(lidar.config, noise_std=0.0, dropout=0.0, seed=0))
    packed = packed_for(scene)

    def cast(row) -> None:
        st = RobotState(float(row[1]), float(row[2]), float(row[3]), t=float(row[0]))
        scan = clean.read(packed, 0, st)
        x, y, _, yaw = clean.mount.world_origin(st)
        truth_map_.update((x, y, yaw), scan.ranges, scan.angles, scan.range_min, scan.range_max)

    return cast


def _on_lattice(a, b) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
    """Both maps' (obstacles, unknown) on the union of their extents (same resolution, cell-aligned origins);
    cells outside a map are unknown there."""
    res = float(a.config.resolution)
    if not math.isclose(res, float(b.config.resolution)):
        raise ConfigError(f"maps of different resolution: {res} vs {b.config.resolution}")
    oa, ob = np.asarray(a.grid.origin, float), np.asarray(b.grid.origin, float)
    off = (ob - oa) / res
    if not np.allclose(off, np.round(off), atol=1e-6):
        raise ConfigError(f"map origins {oa} and {ob} are not on one lattice")
    ha, wa = a.grid.data.shape
    hb, wb = b.grid.data.shape
    dx, dy = int(round(off[0])), int(round(off[1]))
    x0, y0 = min(0, dx), min(0, dy)
    x1, y1 = max(wa, dx + wb), max(ha, dy + hb)
    out = []
    for m, ox, oy in ((a, 0, 0), (b, dx, dy)):
        obs = np.zeros((y1 - y0, x1 - x0), bool)
        unk = np.ones((y1 - y0, x1 - x0), bool)
        h, w = m.grid.data.shape
        obs[oy - y0 : oy - y0 + h, ox - x0 : ox - x0 + w] = m.obstacles
        unk[oy - y0 : oy - y0 + h, ox - x0 : ox - x0 + w] = m.unknown
        out += [obs, unk]
    return out[0], out[1], out[2], out[3], res


def planar_layer(sensed):
    """The planar layer alone of a SensedMap (its planar-scan obstacles and unknown cells; the VLP-16's voxel
    layer left out), as score_maps reads it: the truth map is made of planar scans, so only that layer compares."""
    from types import SimpleNamespace

    return SimpleNamespace(config=sensed.config, grid=sensed.grid, obstacles=sensed.planar_obstacles,
                           unknown=sensed.planar_unknown)


def score_maps(robot_map, truth, config: DetectionConfig | None = None) -> dict:
    """Obstacle and frontier P/R/F1 of ``robot_map`` against ``truth`` (two SensedMaps)."""
    c = config or DetectionConfig()
    obs_r, unk_r, obs_t, unk_t, res = _on_lattice(robot_map, truth)
    fr_r = frontier_mask(obs_r, unk_r, c.min_frontier_cells, c.min_unknown_width)
    fr_t = frontier_mask(obs_t, unk_t, c.min_frontier_cells, c.min_unknown_width)
    return {
        "obstacle": prf(obs_r, obs_t, res, c.tolerance),
        "frontier": prf(fr_r, fr_t, res, c.tolerance),
        "known_cells": {"robot": int((~unk_r).sum()), "truth": int((~unk_t).sum())},
    }


def evaluate_episode(spec: dict) -> dict:
    """One episode (a runner task): ``spec`` = {"kind", "world_seed", "time_limit"?, "tolerance"?, ...}: the
    classic navigator from the generator's start to its goal on the map it builds; the map scored at the end."""
    from lidarnav.navigation.navigator import Navigator, NavigatorConfig
    from lidarnav.planning.base import Goal
    from lidarnav.robot import preset
    from lidarnav.world.generators import generate

    t0 = time.perf_counter()
    dc = DetectionConfig(
        tolerance=float(spec.get("tolerance", 0.10)),
        min_frontier_cells=int(spec.get("min_frontier_cells", 3)),
        truth_every=int(spec.get("truth_every", 1)),
    )
    kind, seed = str(spec["kind"]), int(spec["world_seed"])
    scene = generate(kind, seed)
    robot = preset(str(spec.get("robot", "p3dx")))
    cfg = NavigatorConfig(map="sensed", localization="scan_matching", realism=True,
                          time_limit=spec.get("time_limit"))  # fmt: skip
    nav = Navigator(scene, robot, cfg, seed=seed)
    start, goal = scene.start.center, scene.goal.center
    yaw = math.atan2(goal[1] - start[1], goal[0] - start[0])
    res = nav.run((float(start[0]), float(start[1]), yaw), Goal(float(goal[0]), float(goal[1])))
    if nav.sensed is None:
        raise ConfigError("map detection needs the robot's own map (map='sensed')")
    xs, ys = (start[0], goal[0]), (start[1], goal[1])
    truth = truth_map(scene, res.trajectory, nav.lidar, nav.sensed.config,
                      (min(xs), min(ys), max(xs), max(ys)), dc.truth_every)  # fmt: skip
    s = score_maps(nav.sensed, truth, dc)
    outcome = "success" if res.success else ("collision" if res.collided else "timeout")
    return {
        "outcome": outcome,
        "reason": res.reason,
        "kind": kind,
        "world_seed": seed,
        "path_length_m": round(res.path_length_m, 2),
        "estimate_error_m": round(res.estimate_error_m, 3),
        **{
            f"{k}_{m}": (None if s[k][m] is None else round(s[k][m], 4)) for k in ("obstacle", "frontier") for m in PRF
        },  # fmt: skip
        "obstacle_cells": s["obstacle"]["true"],
        "frontier_cells": s["frontier"]["true"],
        "known_cells": s["known_cells"],
        "wall_s": round(time.perf_counter() - t0, 2),
    }


def _mean(recs: list[dict], key: str) -> float | None:
    v = [r[key] for r in recs if r.get(key) is not None]
    return round(float(np.mean(v)), 4) if v else None


def evaluate(
    kinds: list[str],
    episodes: int,
    seed: int,
    workers: int = 1,
    record_file=None,
    progress: bool = True,
    tolerance: float = 0.10,
    backend: str = "local",
    ray_address: str | None = None,
) -> tuple[dict, list[dict]]:
    """``episodes`` per kind, world seeds from the evaluation range of ``seed`` (>= 10^9, never a training world);
    (summary, records). The summary's rates are means over episodes (cells pooled per episode, not over all)."""
    from lidarnav.eval.runner import run_tasks
    from lidarnav.learning.collect import eval_world_seed
    from lidarnav.world.generators import GENERATORS

    unknown = [k for k in kinds if k not in GENERATORS]
    if unknown or not kinds:
        raise ConfigError(f"eval detection: unknown or no world kinds {unknown or kinds}; known: {sorted(GENERATORS)}")
    if not (isinstance(episodes, int) and episodes >= 1):
        raise ConfigError(f"eval detection: episodes must be >= 1, got {episodes!r}")
    DetectionConfig(tolerance=tolerance)  # validates
    tasks = [
        {"key": f"{k}/{seed}/{i}", "kind": k, "world_seed": eval_world_seed(seed, i), "tolerance": float(tolerance)}
        for k in kinds
        for i in range(episodes)
    ]
    recs = run_tasks(tasks, evaluate_episode, backend=backend, workers=workers, ray_address=ray_address,
                     record_file=record_file, header={"eval": "detection", "version": 1}, progress=progress,
                     desc="map detection")  # fmt: skip
    n = len(recs)
    counts = {k: sum(r["outcome"] == k for r in recs) for k in ("success", "collision", "timeout")}
    summary = {
        "episodes": n,
        **{k: round(v / n, 4) for k, v in counts.items()},
        **{f"{d}_{m}": _mean(recs, f"{d}_{m}") for d in ("obstacle", "frontier") for m in PRF},
        "tolerance_m": float(tolerance),
        "kinds": list(kinds),
        "seed": int(seed),
        "map": "sensed (the robot's own, planar layer judged)",
        "localization": "scan_matching",
        "realism": True,
    }
    return summary, recs


# -- detection around the robot, in its own frame ---------------------------------------------------------------


def _resample(obstacles, unknown, frontier, origin, res: float, pose, offsets: np.ndarray):
    """The three masks read at world points ``pose ⊕ offsets`` (robot-frame (M, 2)); outside the grid: unknown."""
    x, y, th = (float(v) for v in pose)
    c, s = math.cos(th), math.sin(th)
    wx = x + c * offsets[:, 0] - s * offsets[:, 1]
    wy = y + s * offsets[:, 0] + c * offsets[:, 1]
    j = np.floor((wx - float(origin[0])) / res).astype(np.int64)
    i = np.floor((wy - float(origin[1])) / res).astype(np.int64)
    h, w = obstacles.shape
    inside = (i >= 0) & (i < h) & (j >= 0) & (j < w)
    ii, jj = np.where(inside, i, 0), np.where(inside, j, 0)
    return (obstacles[ii, jj] & inside, unknown[ii, jj] | ~inside, frontier[ii, jj] & inside)


class LocalDetectionRecorder:
    """Detection around the robot in its own frame (issue 20): every ``period`` s of a drive (from ``period`` on),
    the robot's map within ``radius`` of where it believes it is, read in its estimated base frame, against the
    truth map of the drive so far within ``radius`` of where it truly is, read in its true base frame — the
    detector judged on what it tells the robot about its surroundings, the drift of the pose estimate left out
    (the global map score of :func:`score_maps` carries it). Frontiers are taken on each whole map, then read the
    same way. Scores are pooled over the snapshots (tolerance-matched cells, as :func:`prf`), on one robot-frame
    lattice of the maps' resolution. Only the planar layer (as :func:`score_maps` with :func:`planar_layer`)."""

    def __init__(self, radius: float = 5.0, period: float = 10.0, config: DetectionConfig | None = None) -> None:
        if not (radius > 0 and period > 0 and math.isfinite(radius) and math.isfinite(period)):
            raise ConfigError(f"LocalDetectionRecorder: radius and period must be > 0, got {radius!r}, {period!r}")
        self.radius, self.period = float(radius), float(period)
        self.config = config or DetectionConfig()
        self.snapshots: list[dict] = []
        self.truth = None  # the truth map of the whole drive, once scored
        self._next = self.period  # from one period on: the first scan alone is not a map
        self._disc_cache = None

    def sample(self, t: float, sensed, est_pose) -> None:
        """Keep the robot's view now (``sensed``: its SensedMap; ``est_pose``: its estimated base pose)."""
        if t < self._next - 1e-9 or sensed is None:
            return
        self._next = t + self.period
        obs, unk = np.array(sensed.planar_obstacles, bool), np.array(sensed.planar_unknown, bool)
        fr = frontier_mask(obs, unk, self.config.min_frontier_cells, self.config.min_unknown_width)
        self.snapshots.append({"t": float(t), "pose": tuple(float(v) for v in est_pose),
                               "masks": _resample(obs, unk, fr, sensed.grid.origin, float(sensed.config.resolution),
                                                  est_pose, self._disc(float(sensed.config.resolution))[0])})

    def _disc(self, res: float) -> tuple[np.ndarray, np.ndarray]:
        """The robot-frame lattice within ``radius``: (offsets (M, 2) of its cells, row-major; the (2n, 2n) mask
        they fill), computed once per resolution."""
        if self._disc_cache is None or self._disc_cache[0] != res:
            n = int(math.ceil(self.radius / res))
            u = (np.arange(-n, n) + 0.5) * res
            gx, gy = np.meshgrid(u, u)
            keep = np.hypot(gx, gy) <= self.radius
            self._disc_cache = (res, np.column_stack([gx[keep], gy[keep]]), keep)
        return self._disc_cache[1], self._disc_cache[2]

    def score(self, scene, trajectory: np.ndarray, lidar, sensed_config, bounds) -> dict:
        """Pooled obstacle and frontier P / R / F1 over the snapshots (None without any), the truth map built
        along ``trajectory`` (the simulator's true rows [t, x, y, theta, ...]) up to each snapshot's time; the map
        of the whole drive is left in ``self.truth`` (equal to :func:`truth_map`'s, so it is built once)."""
        from lidarnav.navigation.costmap_layers import SensedMap

        out = {"snapshots": len(self.snapshots), "radius_m": self.radius, "period_s": self.period}
        tr = np.asarray(trajectory, float)
        if tr.ndim != 2 or tr.shape[1] < 4 or not np.isfinite(tr[:, :4]).all():
            raise ConfigError(f"LocalDetectionRecorder.score: trajectory must be finite rows [t, x, y, theta, ...], "
                              f"got shape {tr.shape}")
        truth = SensedMap(sensed_config, bounds=bounds)
        cast = _truth_caster(scene, lidar, truth)
        res = float(sensed_config.resolution)
        offsets, keep = self._disc(res)
        sums = {k: {"det": 0, "true": 0, "hit_det": 0.0, "hit_true": 0.0} for k in ("obstacle", "frontier")}
        k = 0
        for snap in self.snapshots:
            while k < len(tr) and tr[k, 0] <= snap["t"] + 1e-9:
                cast(tr[k])
                k += 1
            if k == 0:
                continue
            true_pose = tr[k - 1, 1:4]  # the judge reads the truth where the robot truly is (never fed back)
            obs_t, unk_t = np.array(truth.planar_obstacles, bool), np.array(truth.planar_unknown, bool)
            fr_t = frontier_mask(obs_t, unk_t, self.config.min_frontier_cells, self.config.min_unknown_width)
            t_masks = _resample(obs_t, unk_t, fr_t, truth.grid.origin, res, true_pose, offsets)
            for name, a, b in (("obstacle", snap["masks"][0], t_masks[0]), ("frontier", snap["masks"][2], t_masks[2])):
                da, db = np.zeros(keep.shape, bool), np.zeros(keep.shape, bool)
                da[keep], db[keep] = a, b
                r = prf(da, db, res, self.config.tolerance)
                s = sums[name]
                s["det"] += r["detected"]
                s["true"] += r["true"]
                s["hit_det"] += (r["precision"] or 0.0) * r["detected"]
                s["hit_true"] += (r["recall"] or 0.0) * r["true"]
        for row in tr[k:]:  # the rest of the drive: ``self.truth`` is then :func:`truth_map`'s map of all of it
            cast(row)
        self.truth = truth
        for name, s in sums.items():
            p = s["hit_det"] / s["det"] if s["det"] else None
            rc = s["hit_true"] / s["true"] if s["true"] else None
            f1 = None if p is None or rc is None else (0.0 if p + rc == 0 else 2 * p * rc / (p + rc))
            out[name] = ({"precision": p, "recall": rc, "f1": f1, "detected": s["det"], "true": s["true"]}
                         if self.snapshots else None)  # fmt: skip
        return out


def record_local_detection(nav, recorder: LocalDetectionRecorder) -> None:
    """Make ``nav`` offer ``recorder`` its map and pose estimate after each sensing step (the judge's hook)."""
    nav.observers.append(lambda n, reset: recorder.sample(float(n.sim.state.t), n.sensed, n.localizer.pose))
