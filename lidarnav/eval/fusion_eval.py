"""Paper 002's evaluations: Tables 7-8 offline (accuracy / RMSE per corruption) and Tables 5-6 in closed loop.

**Offline** (:func:`evaluate_offline`): the held-out corridor set of seed S (``corridor_loop`` floors from
:func:`~lidarnav.learning.fusion.data.test_world_seed`, other generator parameters than training; collected
into ``out/fusion/test_s{S}`` on first use, or ``data=`` any ``lidarnav dataset fusion --split test``
directory). Every sample is corrupted by each condition of :mod:`lidarnav.learning.fusion.corrupt` with its
own seeded generator (``sample_rng(S, condition, index)``), normalised with the model's training statistics
and predicted. Metrics against the expert's PWM %: RMSE (PWM %) and the discretised accuracy of §6.3.1 — both
prediction and label put in left (< -10 %), straight ([-10, 10] %) or right (> +10 %), the fraction that agree.

**Closed loop** (:func:`evaluate_laps`): ``laps`` laps of unseen floors (test seeds of S, one floor per lap,
alternately counter-clockwise and clockwise from the start tile), the controller driving at 0.5 m/s from the
camera and VLP-16 frames alone, both corrupted live by the same :func:`~lidarnav.learning.fusion.corrupt.apply`
(generator seeded per lap and step), through the :class:`~lidarnav.sim.pwm.PwmActuator` and the realism layer
(latency, scan delay, motor lag, slip; the p3dx preset). Map: none (the network is mapless); localisation: none
(the network uses no pose). The judge (true world) measures progress along the centre line, collisions, and
the minimum distances to the walls on the left and the right at every step (Tables 5-6: their std per lap,
averaged over laps). A lap fails on a collision, when it takes longer than ``time_factor`` x the nominal time
(lap length / v) or when it makes no 0.25 m of progress for 30 s (``stalled``: turned round or stuck).
``model="expert"`` drives the same laps with the demonstrator (the row of the paper's human driver). Laps run
through :func:`lidarnav.eval.runner.run_tasks` (local processes or Ray).
"""

from __future__ import annotations

import hashlib
import math
import time
from pathlib import Path

import numpy as np

from lidarnav.errors import ConfigError

__all__ = ["discretise", "evaluate_laps", "evaluate_offline", "format_tables", "lap_task"]

BAND = 10.0  # % (§6.3.1)


def discretise(pwm: np.ndarray) -> np.ndarray:
    """-1 left (< -10 %), 0 straight, +1 right (> +10 %), the paper's sign."""
    p = np.asarray(pwm, float)
    return np.where(p > BAND, 1, np.where(p < -BAND, -1, 0))


def test_set(seed: int, data: str | None = None, worlds: int = 3, progress: bool = False) -> Path:
    from lidarnav.learning.fusion.data import MANIFEST, collect_fusion

    d = Path(data) if data else Path("out/fusion") / f"test_s{int(seed)}"
    if not (d / MANIFEST).is_file():
        if data:
            raise ConfigError(f"{d}: no {MANIFEST}; collect it with `lidarnav dataset fusion --split test`")
        collect_fusion(d, worlds, seed, "test", progress=progress)
    return d


def evaluate_offline(
    model,
    conditions: list[str],
    seed: int,
    data: str | None = None,
    worlds: int = 3,
    batch: int = 64,
    limit: int | None = None,
) -> dict:
    """``{"model", "samples", "conditions": {name: {"accuracy", "rmse"}}, ...}`` on the held-out set of ``seed``."""
    import torch

    from lidarnav.learning.fusion import corrupt
    from lidarnav.learning.fusion.controller import resolve_fusion_weights
    from lidarnav.learning.fusion.data import load_fusion_data
    from lidarnav.learning.fusion.models import load_fusion

    path = resolve_fusion_weights(model)
    net, stats, meta = load_fusion(path)
    d = test_set(seed, data, worlds)
    ds = load_fusion_data(d, limit)
    cam, lid, y = ds["camera"], ds["lidar"], ds["pwm"].astype(np.float64)
    n = int(y.shape[0])
    out: dict = {}
    t0 = time.perf_counter()
    for name in conditions:
        cond = corrupt.condition(name)
        pred = np.empty(n)
        for b in range(0, n, batch):
            idx = np.arange(b, min(n, b + batch))
            c = cam[idx].astype(np.float32)
            l_ = lid[idx].astype(np.float32)
            for k, i in enumerate(idx):
                c[k], l_[k] = corrupt.apply(cond, c[k], l_[k], corrupt.sample_rng(seed, name, int(i)))
            cn, ln = stats.apply(c, l_)
            with torch.inference_mode():
                pred[idx] = net(torch.from_numpy(cn), torch.from_numpy(ln)).double().numpy()
        out[name] = {
            "accuracy": round(float((discretise(pred) == discretise(y)).mean()), 4),
            "rmse": round(float(np.sqrt(np.mean((pred - y) ** 2))), 3),
        }
    lab = discretise(y)
    return {
        "model": str(model),
        "samples": n,
        "conditions": out,
        "arch": net.config.arch,
        "size": net.config.size,
        "weights": str(path),
        "test_set": str(d),
        "labels": {"left": int((lab < 0).sum()), "straight": int((lab == 0).sum()), "right": int((lab > 0).sum())},
        "wall_s": round(time.perf_counter() - t0, 1),
    }


def format_tables(results: list[dict]) -> str:
    """Tables 7 and 8 (the paper's seven columns; more conditions follow in a long list)."""
    from lidarnav.learning.fusion.corrupt import PAPER_COLUMNS

    cols = [(c, h) for c, h in PAPER_COLUMNS if all(c in r["conditions"] for r in results)]
    lines = []
    for metric, title in (("accuracy", "Table 7: discretised accuracy (%)"), ("rmse", "Table 8: RMSE (PWM %)")):
        lines.append(title)
        lines.append("| model | " + " | ".join(h for _, h in cols) + " |")
        lines.append("|---" * (len(cols) + 1) + "|")
        for r in results:
            vals = [r["conditions"][c][metric] for c, _ in cols]
            txt = [f"{100 * v:.1f}" if metric == "accuracy" else f"{v:.2f}" for v in vals]
            lines.append(f"| {r['model']} | " + " | ".join(txt) + " |")
        lines.append("")
    extra = [c for c in results[0]["conditions"] if c not in dict(cols)] if results else []
    if extra:
        lines.append("Other conditions (accuracy % / RMSE):")
        for c in extra:
            vals = [
                f"{100 * r['conditions'][c]['accuracy']:.1f} / {r['conditions'][c]['rmse']:.2f}"
                for r in results
                if c in r["conditions"]
            ]
            lines.append(f"  {c:28s} " + "   ".join(vals))
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------------------------
# closed loop
# ---------------------------------------------------------------------------------------------------------
def lap_task(spec: dict) -> dict:
    """Runner task: one lap of floor ``world_seed`` in ``direction`` by ``model`` under ``condition``."""
    from lidarnav.geometry import Pose2
    from lidarnav.learning.fusion import corrupt
    from lidarnav.learning.fusion.data import (
        ExpertLoopConfig,
        LoopFollower,
        Sensors,
        drive_laps,
        make_sim,
        side_walls,
        world_params,
    )
    from lidarnav.planning.base import Observation
    from lidarnav.world.generators import generate

    t_wall = time.perf_counter()
    cfg = ExpertLoopConfig()
    scene = generate("corridor_loop", spec["world_seed"], **world_params("test"))
    seed, direction = int(spec["world_seed"]), int(spec["direction"])
    base = {k: spec[k] for k in ("world_seed", "direction", "condition", "model")}
    if spec["model"] == "expert":
        r = drive_laps(scene, cfg, seed, direction, record=False)
        r.pop("arrays")
        return {
            **base,
            "completed": r["completed"],
            "collided": r["collided"],
            "progress": 1.0 if r["completed"] else math.nan,
            "wall_std_left_m": r["wall_std_left_m"],
            "wall_std_right_m": r["wall_std_right_m"],
            "time_s": r["time_s"],
            "wall_s": round(time.perf_counter() - t_wall, 1),
        }
    from lidarnav.learning.fusion.controller import FusionController, FusionControllerConfig
    from lidarnav.robot import Command

    ctl = FusionController(FusionControllerConfig(model=spec["model"]))
    sim = make_sim(scene, cfg, seed)
    judge = LoopFollower(scene.meta["loop"], direction, cfg.lookahead)
    p0, p1 = judge.pts[0], judge.pts[1]
    sim.reset(Pose2(float(p0[0]), float(p0[1]), math.atan2(p1[1] - p0[1], p1[0] - p0[0])), None, seed)
    sim.actuator.reset()
    sensors = Sensors(seed)
    cond = corrupt.condition(spec["condition"])
    t_max = spec["time_factor"] * judge.length / cfg.v
    walls, ms, pwms, fallbacks = [], [], [], 0
    collided = stalled = False
    step = 0
    best_s, best_t = 0.0, 0.0
    while sim.state.t < t_max:
        st = sim.state
        judge.project(st.x, st.y, window=1.5)
        if judge.s >= judge.length:
            break
        if judge.s > best_s + 0.25:
            best_s, best_t = judge.s, st.t
        elif st.t - best_t > spec.get("stall_s", 30.0):
            stalled = True  # no progress along the centre line for stall_s: the lap has failed
            break
        walls.append(side_walls(sim, st.x, st.y, st.theta))
        cam, lid = sensors.read(sim)
        cam, lid = corrupt.apply(cond, cam, lid, corrupt.sample_rng(seed, spec["condition"], step))
        obs = Observation(st.t, (math.nan, math.nan, math.nan), extra={"camera": cam, "lidar": lid})
        cmd = ctl.act(obs)
        info = ctl.last_info
        ms.append(info.get("control_ms", 0.0))
        pwms.append(info.get("pwm", 0.0))
        fallbacks += "fallback" in info
        res = sim.step(cmd if isinstance(cmd, Command) else Command(*cmd))
        step += 1
        if res.collided:
            collided = True
            break
    w = np.asarray(walls, float).reshape(-1, 2)
    return {
        **base,
        "completed": bool(judge.s >= judge.length and not collided),
        "collided": collided,
        "stalled": stalled,
        "progress": round(min(1.0, judge.s / judge.length), 4),
        "wall_std_left_m": float(w[:, 0].std()) if len(w) else math.nan,
        "wall_std_right_m": float(w[:, 1].std()) if len(w) else math.nan,
        "wall_mean_left_m": float(w[:, 0].mean()) if len(w) else math.nan,
        "wall_mean_right_m": float(w[:, 1].mean()) if len(w) else math.nan,
        "time_s": round(float(sim.state.t), 1),
        "steps": step,
        "fallback_steps": fallbacks,
        "pwm_abs_mean": float(np.mean(np.abs(pwms))) if pwms else 0.0,
        "control_ms_mean": float(np.mean(ms)) if ms else 0.0,
        "wall_s": round(time.perf_counter() - t_wall, 1),
    }


def lap_tasks(model: str, condition: str, laps: int, seed: int, time_factor: float = 2.0) -> list[dict]:
    from lidarnav.learning.fusion import corrupt
    from lidarnav.learning.fusion.data import test_world_seed

    corrupt.condition(condition)
    if laps < 1:
        raise ConfigError(f"laps must be >= 1, got {laps}")
    sha = "expert"
    if model != "expert":
        from lidarnav.learning.fusion.controller import resolve_fusion_weights

        sha = hashlib.sha256(resolve_fusion_weights(model).read_bytes()).hexdigest()[:16]
    return [
        {
            "key": f"{model}/{condition}/{i}",
            "model": model,
            "weights_sha": sha,
            "condition": condition,
            "world_seed": test_world_seed(seed, 500 + i),
            "direction": 1 if i % 2 == 0 else -1,
            "time_factor": float(time_factor),
        }
        for i in range(laps)
    ]


def evaluate_laps(
    model: str,
    condition: str,
    laps: int,
    seed: int,
    workers: int = 1,
    backend: str = "local",
    record_file=None,
    progress: bool = False,
) -> dict:
    from lidarnav.eval.runner import run_tasks

    recs = run_tasks(
        lap_tasks(model, condition, laps, seed),
        lap_task,
        backend=backend,
        workers=workers,
        record_file=record_file,
        progress=progress,
        desc="fusion laps",
    )

    def mean(k):
        v = [r[k] for r in recs if r.get(k) is not None and math.isfinite(r[k])]
        return round(float(np.mean(v)), 3) if v else None

    return {
        "laps": len(recs),
        "completed": sum(bool(r["completed"]) for r in recs),
        "collisions": sum(bool(r["collided"]) for r in recs),
        "wall_std_left_m": mean("wall_std_left_m"),
        "wall_std_right_m": mean("wall_std_right_m"),
        "model": model,
        "condition": condition,
        "seed": seed,
        "progress_mean": mean("progress"),
        "conditions_used": "realism layer (p3dx preset: latency, scan delay, motor lag, slip) + PwmActuator "
        "(tau 0.25 s); no map, no localisation (the network sees only camera + LiDAR); unseen test floors",
        "records": recs,
    }
