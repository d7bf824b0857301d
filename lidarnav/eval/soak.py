"""Soak test (issue 23): many environment episodes and navigator missions in one process, watching for leaks.

The work runs in ``rounds`` equal rounds; each round plays its share of

- **environment episodes** — half on ``gymnasium.make("lidarnav/Nav-v0")`` (a new environment, with a new world
  pool, every round; random actions), half on a :class:`~lidarnav.sim.vecsim.NavVecEnv` of ``vec_envs``
  environments (same-step autoreset; every ended environment counts one episode);
- **navigator missions** — a new generated world (``cluttered``, 6 × 6 m, world seed = mission index), a
  start and a goal 1.5–4 m apart, and a new :class:`~lidarnav.navigation.navigator.Navigator` (A* + DWA on the
  map it builds from its scans, odometry + scan matching, the realism layer on) driving it.

After every round (``gc.collect()`` first) it reads the resident memory (``VmRSS`` of ``/proc/self/status``), the
open file descriptors (``/proc/self/fd``) and the threads (``/proc/self/task``, ``threading.active_count()``).
Round 1 is the warm-up (numba compiles, caches fill, the thread pools start); the verdict compares the last round
with it: resident memory may grow by at most ``max_rss_growth`` (5 %), descriptors and threads not at all.

``python benchmarks/soak.py --env-episodes 10000 --missions 1000 [--json]``: a table, then one JSON line;
the exit status is 1 when a bound is broken.
"""

from __future__ import annotations

import gc
import json
import os
import threading
import time
from dataclasses import asdict, dataclass, field

import numpy as np

from lidarnav.errors import ConfigError

__all__ = ["SoakConfig", "main", "process_usage", "run_soak", "soak_table"]


@dataclass(frozen=True)
class SoakConfig:
    env_episodes: int = 10_000
    missions: int = 1_000
    rounds: int = 10
    seed: int = 0
    env_max_steps: int = 40  # steps per environment episode at most (random actions rarely reach a goal)
    vec_envs: int = 8
    world_size: float = 6.0  # m, the mission worlds' side
    mission_time_limit: float = 20.0  # s of simulated time per mission
    max_rss_growth: float = 0.05  # fraction of the warm-up RSS
    max_rss_growth_mb: float | None = None  # or this many MB, whichever is larger (small runs: noise)

    def __post_init__(self) -> None:
        if self.rounds < 2:
            raise ConfigError(f"rounds must be >= 2 (round 1 is the warm-up), got {self.rounds}")
        if self.env_episodes < 0 or self.missions < 0 or self.env_episodes + self.missions == 0:
            raise ConfigError(f"need env_episodes, missions >= 0, not both 0; got {self.env_episodes}, {self.missions}")
        if self.vec_envs < 1 or self.env_max_steps < 1:
            raise ConfigError("vec_envs and env_max_steps must be >= 1")


def _status_kb(key: str) -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(key + ":"):
                return int(line.split()[1])
    raise ConfigError(f"/proc/self/status has no {key}")


def process_usage() -> dict:
    """This process now: resident and peak memory (MB), open descriptors, threads (kernel and Python)."""
    return {
        "rss_mb": round(_status_kb("VmRSS") / 1024.0, 2),
        "peak_rss_mb": round(_status_kb("VmHWM") / 1024.0, 2),
        "fds": len(os.listdir("/proc/self/fd")),
        "threads": len(os.listdir("/proc/self/task")),
        "py_threads": threading.active_count(),
    }


def _share(total: int, rounds: int, r: int) -> int:
    """Round ``r``'s part of ``total`` (the parts add up to ``total``)."""
    return total * (r + 1) // rounds - total * r // rounds


def _env_round(n: int, cfg: SoakConfig, r: int, rng: np.random.Generator) -> tuple[int, int]:
    """``n`` episodes on a fresh Nav-v0 environment; returns (episodes, steps)."""
    import gymnasium as gym

    import lidarnav  # noqa: F401  (registers the environments)

    env = gym.make("lidarnav/Nav-v0", max_steps=cfg.env_max_steps, pool_size=2, world_seed=cfg.seed * 1000 + r)
    steps = 0
    try:
        for k in range(n):
            env.reset(seed=cfg.seed * 1_000_003 + r * 10_007 + k)
            done = False
            while not done:
                _, _, term, trunc, _ = env.step(rng.uniform(-1.0, 1.0, 2))
                steps += 1
                done = term or trunc
    finally:
        env.close()
    return n, steps


def _vec_round(n: int, cfg: SoakConfig, r: int, rng: np.random.Generator) -> tuple[int, int]:
    """Step a fresh NavVecEnv until ``n`` of its episodes have ended; returns (episodes, env steps)."""
    from lidarnav.sim.task import NavTaskConfig
    from lidarnav.sim.vecsim import NavVecEnv

    if n <= 0:
        return 0, 0
    task = NavTaskConfig(max_steps=cfg.env_max_steps, pool_size=2, world_seed=cfg.seed * 1000 + 500 + r)
    env = NavVecEnv(cfg.vec_envs, task, seed=cfg.seed * 1000 + r)
    ended = steps = 0
    try:
        env.reset(seed=cfg.seed * 1000 + r)
        while ended < n:
            _, _, term, trunc, _ = env.step(rng.uniform(-1.0, 1.0, (cfg.vec_envs, 2)).astype(np.float32))
            ended += int(np.count_nonzero(np.logical_or(term, trunc)))
            steps += cfg.vec_envs
    finally:
        env.close()
    return ended, steps


def _missions(first: int, n: int, cfg: SoakConfig) -> dict:
    from lidarnav.navigation.navigator import Navigator, NavigatorConfig
    from lidarnav.planning.base import Goal
    from lidarnav.robot import preset
    from lidarnav.sim.task import StartGoalSampler
    from lidarnav.world.generators import generate

    robot = preset("p3dx")
    nc = NavigatorConfig(time_limit=cfg.mission_time_limit, realism=True)
    out = {"missions": 0, "success": 0, "sim_s": 0.0}
    for m in range(first, first + n):
        ws = cfg.seed * 1_000_000 + m
        scene = generate("cluttered", ws, size=(cfg.world_size, cfg.world_size), n_obstacles=4)
        start, goal = StartGoalSampler(scene, robot, 0.2).sample(np.random.default_rng([ws, 3]), 1.5, 4.0)
        res = Navigator(scene, "p3dx", nc, seed=ws % (2**31)).run(start, Goal(goal[0], goal[1]))
        out["missions"] += 1
        out["success"] += int(bool(res.success))
        out["sim_s"] += float(res.time_s)
    return out


@dataclass
class SoakResult:
    config: dict
    rows: list[dict] = field(default_factory=list)  # one per round: work done so far + process_usage()
    verdict: dict = field(default_factory=dict)
    wall_s: float = 0.0

    def to_dict(self) -> dict:
        return {"config": self.config, **self.verdict, "wall_s": round(self.wall_s, 1), "rounds": self.rows}


def run_soak(config: SoakConfig | None = None, log=None) -> SoakResult:
    """Run the soak (module docstring); ``log(row)`` after each round."""
    cfg = config or SoakConfig()
    rng = np.random.default_rng(cfg.seed)
    res = SoakResult(asdict(cfg))
    t0 = time.perf_counter()
    env_eps = env_steps = vec_eps = vec_steps = missions = success = 0
    sim_s = 0.0
    single = cfg.env_episodes - cfg.env_episodes // 2
    vec = cfg.env_episodes // 2
    for r in range(cfg.rounds):
        e, s = _env_round(_share(single, cfg.rounds, r), cfg, r, rng)
        env_eps, env_steps = env_eps + e, env_steps + s
        e, s = _vec_round(_share(vec, cfg.rounds, r), cfg, r, rng)
        vec_eps, vec_steps = vec_eps + e, vec_steps + s
        n = _share(cfg.missions, cfg.rounds, r)
        m = _missions(missions, n, cfg)
        missions, success, sim_s = missions + m["missions"], success + m["success"], sim_s + m["sim_s"]
        gc.collect()
        row = {
            "round": r + 1,
            "env_episodes": env_eps,
            "vec_episodes": vec_eps,
            "missions": missions,
            "wall_s": round(time.perf_counter() - t0, 1),
            **process_usage(),
        }
        res.rows.append(row)
        if log is not None:
            log(row)
    res.wall_s = time.perf_counter() - t0
    warm, end = res.rows[0], res.rows[-1]
    growth_mb = end["rss_mb"] - warm["rss_mb"]
    allowed_mb = max(cfg.max_rss_growth * warm["rss_mb"], cfg.max_rss_growth_mb or 0.0)
    after = res.rows[1:]
    res.verdict = {
        "env_episodes": env_eps + vec_eps,
        "env_episodes_single": env_eps,
        "env_episodes_vector": vec_eps,
        "env_steps": env_steps + vec_steps,
        "missions": missions,
        "mission_success": round(success / missions, 4) if missions else None,
        "mission_sim_s": round(sim_s, 1),
        "rss_warm_mb": warm["rss_mb"],
        "rss_end_mb": end["rss_mb"],
        "rss_max_after_warmup_mb": max(r["rss_mb"] for r in after),
        "rss_growth_mb": round(growth_mb, 2),
        "rss_growth": round(growth_mb / warm["rss_mb"], 4),
        "rss_allowed_mb": round(allowed_mb, 2),
        "peak_rss_mb": end["peak_rss_mb"],
        "fds_warm": warm["fds"],
        "fds_end": end["fds"],
        "fds_max": max(r["fds"] for r in after),
        "threads_warm": warm["threads"],
        "threads_end": end["threads"],
        "threads_max": max(r["threads"] for r in after),
        "py_threads_warm": warm["py_threads"],
        "py_threads_end": end["py_threads"],
    }
    v = res.verdict
    v["ok_rss"] = bool(growth_mb <= allowed_mb)
    v["ok_fds"] = bool(v["fds_max"] <= v["fds_warm"])
    v["ok_threads"] = bool(v["threads_max"] <= v["threads_warm"] and end["py_threads"] <= warm["py_threads"])
    v["ok"] = v["ok_rss"] and v["ok_fds"] and v["ok_threads"]
    return res


def soak_table(res: SoakResult) -> str:
    head = f"{'round':>5} {'env eps':>8} {'vec eps':>8} {'missions':>8} {'wall s':>8} {'RSS MB':>9} " \
           f"{'fds':>5} {'threads':>7} {'py thr':>6}"
    lines = [head, "-" * len(head)]
    for r in res.rows:
        lines.append(
            f"{r['round']:>5} {r['env_episodes']:>8} {r['vec_episodes']:>8} {r['missions']:>8} {r['wall_s']:>8.1f} "
            f"{r['rss_mb']:>9.1f} {r['fds']:>5} {r['threads']:>7} {r['py_threads']:>6}"
        )
    v = res.verdict
    pct = 100.0 * v["rss_growth"]
    lines.append(
        f"after warm-up (round 1 -> {len(res.rows)}): RSS {v['rss_warm_mb']:.1f} -> {v['rss_end_mb']:.1f} MB "
        f"({pct:+.2f} %, allowed {v['rss_allowed_mb']:.1f} MB) {'ok' if v['ok_rss'] else 'GROWS'}; "
        f"fds {v['fds_warm']} -> {v['fds_end']} {'ok' if v['ok_fds'] else 'LEAK'}; "
        f"threads {v['threads_warm']} -> {v['threads_end']} {'ok' if v['ok_threads'] else 'LEAK'}"
    )
    return "\n".join(lines)


def main(argv=None) -> int:
    import argparse
    import sys

    p = argparse.ArgumentParser(prog="benchmarks/soak.py", description=__doc__.split("\n")[0])
    d = SoakConfig()
    p.add_argument("--env-episodes", type=int, default=d.env_episodes)
    p.add_argument("--missions", type=int, default=d.missions)
    p.add_argument("--rounds", type=int, default=d.rounds, help="measurement points; round 1 is the warm-up")
    p.add_argument("--seed", type=int, default=d.seed)
    p.add_argument("--max-rss-growth", type=float, default=d.max_rss_growth, help="fraction of the warm-up RSS")
    p.add_argument("--json", action="store_true", help="print only the JSON line")
    p.add_argument("--out", help="also write the JSON (with every round) to this file")
    a = p.parse_args(argv)
    cfg = SoakConfig(env_episodes=a.env_episodes, missions=a.missions, rounds=a.rounds, seed=a.seed,
                     max_rss_growth=a.max_rss_growth)

    def log(row: dict) -> None:
        if not a.json:
            print(f"round {row['round']}/{cfg.rounds}: {row['env_episodes'] + row['vec_episodes']} episodes, "
                  f"{row['missions']} missions, RSS {row['rss_mb']:.1f} MB, fds {row['fds']}, "
                  f"threads {row['threads']} ({row['wall_s']:.0f} s)", file=sys.stderr, flush=True)

    res = run_soak(cfg, log)
    d = res.to_dict()
    if a.out:
        from lidarnav.fileio import atomic_write_text

        atomic_write_text(a.out, json.dumps(d, indent=1) + "\n")
    if not a.json:
        print(soak_table(res))
    print(json.dumps({k: v for k, v in d.items() if k != "rounds"}))
    return 0 if res.verdict["ok"] else 1


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
