"""Training-world diversity (issue 26): each training world draws its generator parameters and its materials.

A mapless policy learnt in one kind of world fails where the geometry or the surfaces differ (issue 26: 0.68 on
unseen kinds). Two ingredients widen the training worlds without touching any test world:

- ``world_param_ranges``: ``{kind: {parameter: [lo, hi]}}`` (a uniform draw; integers when both ends are
  integers) or ``{kind: {parameter: {"choice": [v, ...]}}}`` — each training world of that kind draws its own value
  from ``default_rng([world_seed, 13])``, over the recipe's fixed ``world_params``;
- ``surface_mix``: ``{"glass": f, "black": f}`` — each training world re-makes a share ``U(0, f)`` of its solids
  in that material (glass returns 30 % of the beams, black 15 %: the fault registry's materials), drawn from
  ``default_rng([world_seed, 17])``; the geometry is unchanged.

:func:`training_world` is the one place the collection and the DAgger rounds make a training world. Evaluation
worlds (``il_eval.make_episodes``, seeds >= 10^9) never pass through it, and it refuses an evaluation seed.
"""

from __future__ import annotations

import dataclasses
import inspect
import math

import numpy as np

from lidarnav.errors import ConfigError

SURFACES = ("glass", "black")


def check_ranges(ranges: dict) -> dict:
    """Validate ``world_param_ranges`` against the generators' signatures; returns it (plain dicts)."""
    from lidarnav.world.generators import GENERATORS

    if not isinstance(ranges, dict):
        raise ConfigError(f"world_param_ranges: expected {{kind: {{parameter: [lo, hi]}}}}, got {ranges!r}")
    out = {}
    for kind, params in ranges.items():
        if kind not in GENERATORS:
            raise ConfigError(f"world_param_ranges: unknown world kind {kind!r}; known: "
                              f"{', '.join(sorted(GENERATORS))}")
        if not isinstance(params, dict):
            raise ConfigError(f"world_param_ranges.{kind}: expected {{parameter: [lo, hi]}}, got {params!r}")
        names = [p for p in inspect.signature(GENERATORS[kind]).parameters if p != "seed"] + ["min_height"]
        for p, spec in params.items():
            where = f"world_param_ranges.{kind}.{p}"
            if p not in names:
                raise ConfigError(f"{where}: {kind} has no parameter {p!r}; known: {', '.join(names)}")
            if isinstance(spec, dict):
                if set(spec) != {"choice"} or not isinstance(spec["choice"], list) or not spec["choice"]:
                    raise ConfigError(f"{where}: expected {{choice: [v, ...]}}, got {spec!r}")
                continue
            ok = (isinstance(spec, list | tuple) and len(spec) == 2
                  and all(isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in spec)
                  and spec[0] <= spec[1])
            if not ok:
                raise ConfigError(f"{where}: expected [lo, hi] with lo <= hi, got {spec!r}")
        out[kind] = {p: (dict(s) if isinstance(s, dict) else list(s)) for p, s in params.items()}
    return out


def check_surfaces(mix: dict) -> dict:
    if not isinstance(mix, dict):
        raise ConfigError(f"surface_mix: expected {{material: max fraction}}, got {mix!r}")
    for m, f in mix.items():
        if m not in SURFACES:
            raise ConfigError(f"surface_mix: unknown material {m!r}; known: {', '.join(SURFACES)}")
        if isinstance(f, bool) or not isinstance(f, int | float) or not 0.0 <= f <= 1.0:
            raise ConfigError(f"surface_mix.{m}: expected a fraction in [0, 1], got {f!r}")
    if sum(float(f) for f in mix.values()) > 1.0:
        raise ConfigError(f"surface_mix: the fractions add up to more than 1 ({mix!r})")
    return {m: float(f) for m, f in mix.items()}


def draw_params(kind: str, world_seed: int, fixed: dict | None = None, ranges: dict | None = None) -> dict:
    """The generator parameters of training world ``kind``/``world_seed``: ``fixed``, then each ranged one drawn
    from ``default_rng([world_seed, 13])`` in sorted parameter order (so adding a kind's range leaves the others')."""
    out = dict(fixed or {})
    spec = (ranges or {}).get(kind) or {}
    if not spec:
        return out
    rng = np.random.default_rng([int(world_seed) % (2**63), 13])
    for p in sorted(spec):
        s = spec[p]
        if isinstance(s, dict):
            out[p] = s["choice"][int(rng.integers(len(s["choice"])))]
        elif all(isinstance(v, int) for v in s):
            out[p] = int(rng.integers(int(s[0]), int(s[1]) + 1))
        else:
            out[p] = float(rng.uniform(float(s[0]), float(s[1])))
    return out


def mix_surfaces(scene, world_seed: int, mix: dict | None):
    """``scene`` with a drawn share of its solids re-made of each material of ``mix`` (geometry unchanged);
    ``scene`` itself when ``mix`` is empty. ``meta["surface_mix"]`` records the shares drawn."""
    if not mix:
        return scene
    from lidarnav.sim.faults import BLACK

    rng = np.random.default_rng([int(world_seed) % (2**63), 17])
    mats = dict(scene.materials)
    shares = {m: float(rng.uniform(0.0, f)) for m, f in sorted(mix.items())}
    u = rng.random(len(scene.solids))
    lo = 0.0
    material = np.full(len(scene.solids), "", dtype=object)
    for m, share in shares.items():
        material[(u >= lo) & (u < lo + share)] = m
        lo += share
    if "black" in shares:
        mats["black"] = BLACK
    solids = [dataclasses.replace(s, material=m) if m else s for s, m in zip(scene.solids, material, strict=True)]
    meta = {**dict(getattr(scene, "meta", {}) or {}), "surface_mix": {m: round(v, 4) for m, v in shares.items()}}
    return dataclasses.replace(scene, solids=solids, materials=mats, meta=meta)


def training_world(kind: str, world_seed: int, config) -> object:
    """Training world ``kind``/``world_seed`` as the expert config ``config`` (ExpertConfig) makes it: its fixed
    ``world_params``, the drawn ``world_param_ranges`` and ``surface_mix``. Refuses an evaluation seed."""
    from lidarnav.learning.collect import is_training_seed
    from lidarnav.world.generators import generate

    ranges = getattr(config, "world_param_ranges", None) or {}
    mix = getattr(config, "surface_mix", None) or {}
    if (ranges or mix) and not is_training_seed(int(world_seed)):
        raise ConfigError(f"training_world: {world_seed} is an evaluation world seed (>= 10^9); diversity is for "
                          f"training worlds only")
    params = draw_params(kind, world_seed, config.world_params.get(kind, {}), ranges)
    try:
        scene = generate(kind, int(world_seed), **params)
    except ConfigError as e:
        if not ranges.get(kind):
            raise
        raise ConfigError(f"training world {kind}/{world_seed} with the drawn parameters {params}: {e} (narrow "
                          f"world_param_ranges.{kind})") from None
    if ranges.get(kind):
        scene = dataclasses.replace(scene, meta={**dict(scene.meta or {}), "drawn_params": {
            p: params[p] for p in sorted(ranges[kind])}})
    return mix_surfaces(scene, world_seed, mix)


def world_diversity_meta(scene) -> dict:
    """What a tour's metadata records of its world's diversity draws (empty for an undiversified world)."""
    m = dict(getattr(scene, "meta", {}) or {})
    return {k: m[k] for k in ("drawn_params", "surface_mix") if k in m}
