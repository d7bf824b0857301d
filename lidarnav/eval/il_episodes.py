"""Episodes of :mod:`lidarnav.eval.il_eval`: seeded worlds (generated kinds or given world files), start and goal
sampled like the expert's legs, and the paper's UE1-UE4 protocol."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from lidarnav.errors import ConfigError, SpawnError
from lidarnav.eval.il_config import ILEvalConfig


@dataclass(frozen=True)
class Episode:
    """One evaluation episode: world ``kind``/``world_seed`` (+ generator ``params``), start pose, goal."""

    index: int
    kind: str
    world_seed: int
    start: tuple[float, float, float]
    goal: tuple[float, float, float]  # x, y, θ_T (bearing start -> goal)
    params: dict = field(default_factory=dict)
    name: str = ""  # paper protocol: UE1..UE4
    world_file: str = ""  # a given world (scene YAML/JSON, ROS map YAML, BARN .world, MovingAI .map) instead of kind

    @property
    def distance(self) -> float:
        return math.hypot(self.goal[0] - self.start[0], self.goal[1] - self.start[1])

    def scene(self):
        if self.world_file:
            return _world_from_file(self.world_file)
        from lidarnav.world.generators import generate

        return generate(self.kind, int(self.world_seed), **dict(self.params))


_FILE_WORLDS: dict[str, object] = {}


def _world_from_file(path: str):
    """The scene of a world file (cached per process: a worker loads each file once)."""
    from lidarnav.world.importers import import_world

    if path not in _FILE_WORLDS:
        _FILE_WORLDS[path] = import_world(path)
    return _FILE_WORLDS[path]


WORLD_SUFFIXES = (".yaml", ".yml", ".json", ".world", ".world.gz", ".map")


def world_files(paths) -> list[str]:
    """World files from paths and comma-separated lists; a folder stands for its world files (sorted, not
    recursive). A missing path or an empty list is a ConfigError."""
    from pathlib import Path

    out: list[str] = []
    for item in paths:
        for part in str(item).split(","):
            if not part.strip():
                continue
            p = Path(part.strip())
            if p.is_dir():
                found = sorted(q for q in p.iterdir() if q.is_file() and q.name.lower().endswith(WORLD_SUFFIXES))
                if not found:
                    raise ConfigError(f"--worlds: folder {p} holds no world files ({', '.join(WORLD_SUFFIXES)})")
                out.extend(str(q) for q in found)
            elif p.is_file():
                out.append(str(p))
            else:
                raise ConfigError(f"--worlds: {p} does not exist")
    if not out:
        raise ConfigError("--worlds needs at least one world file")
    return out


# ---------------------------------------------------------------------------------------------------------
# episodes
# ---------------------------------------------------------------------------------------------------------
def sample_start_goal(scene, robot, config: ILEvalConfig, rng: np.random.Generator, n_goals: int = 1):
    """A start pose and ``n_goals`` goals (x, y, θ_T) for it, as described in the module docstring."""
    from lidarnav.learning.expert import free_cells, within_detour

    xy, lab, cells = free_cells(scene, robot, config.clearance, "start and goal")
    counts = np.bincount(lab).astype(float)
    counts[0] = 0.0
    w = counts[lab]
    if w.sum() <= 0:
        raise SpawnError(f"{scene.name or 'scene'}: no connected free space for start and goal")
    for _attempt in range(50):
        i0 = int(rng.choice(len(xy), p=w / w.sum()))
        same = np.flatnonzero(lab == lab[i0])
        d = np.hypot(*(xy[same] - xy[i0]).T)
        keep = (d >= config.min_leg) & (d <= config.max_leg)
        if keep.any():
            keep &= within_detour(cells, i0, same, d, config.max_detour)
        ok = same[keep]
        goals_i: list[int] = []
        for j in rng.permutation(ok):  # goals at least min_separation from each other
            if all(math.hypot(*(xy[j] - xy[g])) >= config.min_separation for g in goals_i):
                goals_i.append(int(j))
                if len(goals_i) == n_goals:
                    break
        if len(goals_i) == n_goals:
            sx, sy = (float(v) for v in xy[i0])
            goals = []
            for gi in goals_i:
                gx, gy = (float(v) for v in xy[gi])
                goals.append((gx, gy, math.atan2(gy - sy, gx - sx)))
            yaw = goals[0][2] + float(rng.uniform(-config.start_yaw_jitter, config.start_yaw_jitter))
            yaw = (yaw + math.pi) % (2 * math.pi) - math.pi
            return (sx, sy, yaw), goals
    raise SpawnError(
        f"{scene.name or 'scene'}: no start with {n_goals} goal(s) {config.min_leg}-{config.max_leg} m away "
        f"in its connected free space"
    )


def make_episodes(kinds, n: int, seed: int, config: ILEvalConfig | None = None) -> list[Episode]:
    """``n`` episodes over ``kinds`` (interleaved); episode ``i`` in world ``eval_world_seed(seed, i)``."""
    from lidarnav.learning.collect import eval_world_seed, is_training_seed
    from lidarnav.robot import preset
    from lidarnav.world.generators import GENERATORS, generate

    cfg = config or ILEvalConfig()
    kinds = [k.strip() for k in kinds if k.strip()]
    if not kinds:
        raise ConfigError("kinds must name at least one world generator")
    unknown = [k for k in kinds if k not in GENERATORS]
    if unknown:
        raise ConfigError(f"unknown world kind(s) {', '.join(unknown)}; known: {', '.join(sorted(GENERATORS))}")
    if n < 1:
        raise ConfigError(f"episodes must be >= 1, got {n}")
    robot = preset(cfg.robot)
    out = []
    for i in range(int(n)):
        kind = kinds[i % len(kinds)]
        ws = eval_world_seed(seed, i)
        assert not is_training_seed(ws)
        params = dict(cfg.world_params.get(kind, {}))
        scene = generate(kind, ws, **params)
        start, goals = sample_start_goal(scene, robot, cfg, np.random.default_rng([ws, 7]))
        out.append(Episode(i, kind, ws, start, goals[0], params))
    return out


def make_world_episodes(paths, n: int, seed: int, config: ILEvalConfig | None = None) -> list[Episode]:
    """``n`` episodes over given world files (round robin): episode ``i`` draws its start and goal in world
    ``paths[i % len(paths)]`` from ``default_rng([seed, i, 11])`` with the same rules as the generated episodes
    (free space with ``clearance``, one connected component, ``min_leg``..``max_leg`` apart, route at most
    ``max_detour`` x the straight line); its sensor seeds come from ``eval_world_seed(seed, i)``. A world with no
    such pair is a SpawnError naming it."""
    from pathlib import Path

    from lidarnav.learning.collect import eval_world_seed
    from lidarnav.robot import preset

    cfg = config or ILEvalConfig()
    files = world_files(paths)
    if n < 1:
        raise ConfigError(f"episodes must be >= 1, got {n}")
    robot = preset(cfg.robot)
    out = []
    for i in range(int(n)):
        f = files[i % len(files)]
        scene = _world_from_file(f)
        try:
            start, goals = sample_start_goal(scene, robot, cfg, np.random.default_rng([int(seed), i, 11]))
        except SpawnError as e:
            raise SpawnError(f"{f}: {e}") from None
        out.append(Episode(i, Path(f).name, eval_world_seed(seed, i), start, goals[0], {}, world_file=f))
    return out


# ---------------------------------------------------------------------------------------------------------
# the paper's protocol (§V): four unseen environments, five goals each
# ---------------------------------------------------------------------------------------------------------
# UE1/UE2 indoor corridors, UE3/UE4 indoor halls; UE4 is "a wide open space with a lot of glass and clutter"
# with a large pillar: box pillars far apart, a glass curtain wall, free-standing panes and heavy clutter.
PAPER_ENVIRONMENTS: dict[str, tuple[str, dict]] = {
    "UE1": ("corridor", {"layout": "L", "n_clutter": 2}),
    "UE2": ("corridor", {"layout": "T", "n_clutter": 4}),
    "UE3": ("hall", {"glass_facade": False, "n_glass": 0, "n_clutter": 8}),
    "UE4": (
        "hall",
        {"pillar_shape": "box", "pillar_spacing": 7.0, "glass_facade": True, "n_glass": 5, "n_clutter": 30},
    ),
}


def paper_episodes(seed: int, config: ILEvalConfig | None = None, goals: int = 5) -> list[Episode]:
    """UE1..UE4 (world seeds ``eval_world_seed(seed, 900 + k)``), one start pose and ``goals`` goals each (at least
    ``min_separation`` apart); the start faces the first goal (± the yaw jitter), the others lie where they lie."""
    from lidarnav.learning.collect import eval_world_seed
    from lidarnav.robot import preset
    from lidarnav.world.generators import generate

    cfg = config or ILEvalConfig()
    robot = preset(cfg.robot)
    eps: list[Episode] = []
    for k, (name, (kind, params)) in enumerate(PAPER_ENVIRONMENTS.items()):
        ws = eval_world_seed(seed, 900 + k)
        scene = generate(kind, ws, **params)
        start, gl = sample_start_goal(scene, robot, cfg, np.random.default_rng([ws, 11]), n_goals=goals)
        for g in gl:  # one start pose for all goals, as the paper's robot placed at its starting point
            eps.append(Episode(len(eps), kind, ws, start, g, dict(params), name))
    return eps
