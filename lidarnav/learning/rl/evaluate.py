"""``lidarnav eval rl``: a TD3 actor on random start/goal episodes in unseen worlds.

Worlds: ``pool`` worlds of the kinds the model was trained on (or ``kinds``), world seeds
``eval_world_seed(S, i)`` = 10⁹ + S·10⁶ + i — the evaluation range, which no training pool reaches
(training pools lie below 10⁹, :mod:`lidarnav.learning.rl.config`). Episodes are split into tasks of ``chunk``
episodes, each a :class:`~lidarnav.sim.vecsim.VecSim` of that many robots, every robot one episode (world
drawn from the pool, start/goal 1–8 m apart, seeded by S and the chunk), run by :mod:`lidarnav.eval.runner`
(local processes, resumable with ``record_file``): the records depend on the spec only, not on the workers.

Conditions (default): the realism layer of the robot's preset (latency, scan delay, motor lag, slip), the
training sensor noise, and the **estimated pose**: the goal the actor sees is computed from wheel odometry
(the wheels' twist, what the encoders measure, with the preset's multiplicative ``odometry_noise`` per reading,
integrated from the known start pose), not from the true pose; ``localization="ground_truth"`` gives the
actor the true relative goal, as in training. The true world judges: success = the true position within
``goal_radius`` (0.3 m) of the goal (the episode ends there, the robot need not stop), collision = the true
footprint touching a solid, timeout = ``max_steps`` (500 steps, 50 s) without either. ``mean_time_s`` is the
mean simulated time of the successful episodes.
"""

from __future__ import annotations

import math

import numpy as np

from lidarnav.errors import ConfigError

__all__ = ["evaluate_rl", "rl_episode_task", "run_episodes", "summarise_rl"]

LOCALIZATION = ("odometry", "ground_truth")


def run_episodes(policy_fn, sim, episodes: int, seed: int, localization: str = "ground_truth",
                 odometry_noise: float = 0.0) -> dict:  # fmt: skip
    """Each of the first ``episodes`` envs of ``sim`` runs one episode with ``policy_fn(obs (N, d)) -> (N, 2)``.
    ``localization="odometry"``: the polar goal of the observation is computed from a wheel-odometry estimate."""
    if localization not in LOCALIZATION:
        raise ConfigError(f"localization must be one of {LOCALIZATION}, got {localization!r}")
    n, c = sim.num_envs, sim.config
    if episodes > n:
        raise ConfigError(f"{episodes} episodes need that many envs, the sim has {n}")
    obs = sim.reset(seed)
    est = sim.state[:, :3].copy()
    goal = sim.goal.copy()
    starts = sim.state[:, :3].copy()
    rng = np.random.default_rng(seed + 31337)
    running = np.zeros(n, bool)
    running[:episodes] = True
    outcome = np.full(n, "", dtype=object)
    steps = np.zeros(n, np.int64)
    path = np.zeros(n)
    max_err = np.zeros(n)
    while running.any():
        o = obs
        if localization == "odometry":
            o = obs.copy()
            dx, dy = goal[:, 0] - est[:, 0], goal[:, 1] - est[:, 1]
            o[:, -2] = np.minimum(np.hypot(dx, dy) / c.goal_norm, 1.0)
            o[:, -1] = ((np.arctan2(dy, dx) - est[:, 2] + math.pi) % (2 * math.pi) - math.pi) / math.pi
        a = policy_fn(o)
        prev = sim.state[:, :2].copy()
        obs, _, term, trunc, inf = sim.step(a)
        moved = np.hypot(*(sim.state[:, :2] - prev).T)
        done = (term | trunc) & running
        if done.any():  # an env that ended was reset: its motion this step is up to its final state
            fi = {int(i): j for j, i in enumerate(inf["final_index"])}
            for i in np.flatnonzero(done):
                fs = inf["final_state"][fi[int(i)]]
                moved[i] = math.hypot(fs[0] - prev[i, 0], fs[1] - prev[i, 1])
                outcome[i] = "goal" if inf["goal_reached"][i] else "collision" if inf["collision"][i] else "timeout"
        path[running] += moved[running]
        steps[running] += 1
        if localization == "odometry":
            v, w = sim.wheel_v, sim.wheel_omega
            if odometry_noise > 0:
                v = v * (1 + rng.normal(0, odometry_noise, n))
                w = w * (1 + rng.normal(0, odometry_noise, n))
            th = est[:, 2] + 0.5 * w * c.dt
            est[:, 0] += v * c.dt * np.cos(th)
            est[:, 1] += v * c.dt * np.sin(th)
            est[:, 2] = (est[:, 2] + w * c.dt + math.pi) % (2 * math.pi) - math.pi
            err = np.hypot(*(est[:, :2] - sim.state[:, :2]).T)
            max_err[running & ~done] = np.maximum(max_err[running & ~done], err[running & ~done])
        running &= ~done
    k = slice(0, episodes)
    return {
        "outcome": outcome[k].tolist(),
        "steps": steps[k].tolist(),
        "time_s": (steps[k] * c.dt).round(3).tolist(),
        "path_m": path[k].round(3).tolist(),
        "pose_error_max_m": max_err[k].round(3).tolist(),
        "start": starts[k].round(4).tolist(),
        "goal": goal[k].round(4).tolist(),
        "world": [int(s) for s in sim.scene_ids[k]],
    }


def rl_episode_task(spec: dict) -> dict:
    """Runner task: one chunk of episodes (module-level, pickled by reference)."""
    import torch

    from lidarnav.learning.rl.controller import TD3Controller, TD3ControllerConfig
    from lidarnav.sim.realism import realism_config
    from lidarnav.sim.task import NavTaskConfig
    from lidarnav.sim.vecsim import VecSim

    torch.set_num_threads(1)
    task = NavTaskConfig(**{**spec["task"], "world_kinds": tuple(spec["task"]["world_kinds"])})
    ctl = TD3Controller(TD3ControllerConfig(model=spec["model"], jit=False), task=task)
    rc = realism_config(task.robot, {}, spec["seed"]) if spec["realism"] else None
    sim = VecSim(spec["episodes"], task, seed=spec["seed"], realism=rc)
    noise = rc.odometry_noise if rc is not None else 0.0
    return run_episodes(ctl.action, sim, spec["episodes"], spec["seed"], spec["localization"], noise)


def summarise_rl(records: list[dict]) -> dict:
    out = [o for r in records for o in r["outcome"]]
    t = [ti for r in records for ti, o in zip(r["time_s"], r["outcome"], strict=True) if o == "goal"]
    n = len(out)
    if n == 0:
        return {"episodes": 0, "success": 0.0, "collision": 0.0, "timeout": 0.0, "mean_time_s": None}
    return {
        "episodes": n,
        "success": round(out.count("goal") / n, 4),
        "collision": round(out.count("collision") / n, 4),
        "timeout": round(out.count("timeout") / n, 4),
        "mean_time_s": round(float(np.mean(t)), 3) if t else None,
    }


def evaluate_rl(model: str, episodes: int, seed: int, workers: int = 1, kinds: tuple[str, ...] | None = None,
                pool: int = 100, chunk: int = 100, localization: str = "odometry", realism: bool = True,
                record_file=None, progress: bool = True, backend: str = "local",
                ray_address: str | None = None) -> tuple[dict, list[dict]]:  # fmt: skip
    """(summary, records) of ``episodes`` episodes of the model on unseen worlds of seed ``seed``; ``backend`` /
    ``ray_address`` as :func:`lidarnav.eval.runner.run_tasks` (same records either way)."""
    from lidarnav.eval.runner import run_tasks
    from lidarnav.learning.collect import eval_world_seed
    from lidarnav.learning.dataset import file_sha256
    from lidarnav.learning.rl.weights import load_actor, resolve_rl_weights

    if episodes < 1 or chunk < 1 or pool < 1:
        raise ConfigError("episodes, chunk and pool must be >= 1")
    if localization not in LOCALIZATION:
        raise ConfigError(f"localization must be one of {LOCALIZATION}, got {localization!r}")
    path = resolve_rl_weights(model)
    _, meta = load_actor(path)
    tr = (meta.get("train") or {}).get("config", {}).get("task", {})
    task = {k: v for k, v in tr.items() if k not in ("world_seed", "pool_size")}
    task["world_kinds"] = list(kinds) if kinds else list(tr.get("world_kinds", ["cluttered"]))
    task.update(world_seed=eval_world_seed(seed, 0), pool_size=int(pool))
    sha = file_sha256(path)
    specs = []
    for j, start in enumerate(range(0, episodes, chunk)):
        m = min(chunk, episodes - start)
        specs.append({"key": f"rl/{seed}/{j}", "model": str(path), "weights_sha256": sha, "task": task,
                      "seed": int(seed) * 100_003 + j, "episodes": m, "localization": localization,
                      "realism": bool(realism)})  # fmt: skip
    recs = run_tasks(specs, rl_episode_task, backend=backend, workers=workers, ray_address=ray_address,
                     record_file=record_file, progress=progress, desc="eval rl",
                     header={"eval": "rl", "model_sha256": sha})  # fmt: skip
    return summarise_rl(recs), recs
