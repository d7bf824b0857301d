"""``lidarnav eval faults``: every registered controller under every registered fault, on the same episodes.

Controllers (:func:`fault_controllers`) come from the registries, so a new one is picked up without touching
this file: each local controller the classic navigator can drive (``lidarnav.planning.base.CONTROLLERS``, but
the learned ones and the wheel-level PID) as ``classic-NAME`` — the navigator on its sensed map with
scan-matching localisation — and each shipped learned model (``lidarnav/learning/weights/*.pt``) by its name.
Faults are :data:`lidarnav.sim.faults.FAULTS`. Every cell runs the same episodes (``il_eval.make_episodes``:
seeded worlds of ``kinds``, start/goal pairs, the realism layer on) with that fault, optionally behind the
collision monitor (``safety``, :mod:`lidarnav.navigation.safety`). A fault on a sensor the controller's loop does
not have (camera, IMU: none of today's controllers reads them) is reported as not applicable, not run.

Per cell: episodes, success, collision, timeout, stopped (at rest off the goal), mean speed at collision (true
|v| just before the contact) and the success interval (Wilson, 95 %). Results: ``OUT/faults.json`` (cells +
run settings), ``OUT/faults.csv``, ``OUT/faults.png`` (heat maps controller × fault of success and collision),
and per cell ``OUT/cells/CONTROLLER__FAULT.json`` with every episode record; a rerun skips finished cells and
resumes a cell cut short (:mod:`lidarnav.eval.records`).
"""

from __future__ import annotations

import csv
import io
import json
import math
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

from lidarnav.errors import ConfigError
from lidarnav.fileio import atomic_write_bytes, atomic_write_text

__all__ = ["applies", "fault_controllers", "run_matrix", "matrix_table"]

# local controllers the navigator cannot drive through a global path
_NOT_NAVIGATOR = ("pid-wheel",)


def fault_controllers() -> dict[str, tuple[str, str | None]]:
    """name -> (il_eval controller, model): ``classic-dwa``, ``classic-pure-pursuit``, ..., then each shipped
    goal-reaching learned model (paper 000's)."""
    import lidarnav.learning.il_controller  # noqa: F401  (registers the learned controllers)
    import lidarnav.planning.dwa  # noqa: F401
    import lidarnav.planning.pure_pursuit  # noqa: F401
    from lidarnav.planning.base import CONTROLLERS

    out: dict[str, tuple[str, str | None]] = {}
    for name, make in CONTROLLERS.items():
        # the navigator's local planners only (lidarnav.planning): learned controllers registered by a module
        # imported earlier (the fusion networks, il-*) are not local planners for a global path
        if not getattr(make, "__module__", "").startswith("lidarnav.planning.") or name in _NOT_NAVIGATOR:
            continue
        out[f"classic-{name}"] = ("classic", name)
    from lidarnav.learning.il_controller import SHIPPED_MODELS, WEIGHTS_DIR

    # the shipped goal-reaching models only: the fusion networks (paper 002) steer along corridors at a set speed
    # and take no goal, so they are judged on their own laps, not in these start/goal episodes
    for name in sorted(SHIPPED_MODELS):
        if (WEIGHTS_DIR / SHIPPED_MODELS[name]).is_file():
            out[name] = ("auto", name)
    return out


def applies(fault) -> bool:
    """Whether the fault hits anything in a controller's loop (LiDAR, odometry, realism, actuator, world): every
    controller of today has the same sensors, and none reads the camera or the IMU."""
    return bool(
        fault.lidar is not None
        or fault.odometry is not None
        or fault.odometry_scale
        or fault.realism
        or fault.actuator is not None
        or fault.surfaces is not None
        or fault.name == "none"
    )


def cell_summary(recs: list[dict]) -> dict:
    """A cell's rates (success, collision, timeout, stopped), mean collision speed and success interval."""
    from lidarnav.eval.stats import wilson_interval

    n = len(recs)
    k = {o: sum(r["outcome"] == o for r in recs) for o in ("success", "collision", "timeout", "stopped")}
    speeds = [r.get("collision_speed_mps", 0.0) for r in recs if r["outcome"] == "collision"]
    return {
        "episodes": n,
        "success": round(k["success"] / n, 4) if n else math.nan,
        "collision": round(k["collision"] / n, 4) if n else math.nan,
        "timeout": round(k["timeout"] / n, 4) if n else math.nan,
        "stopped": round(k["stopped"] / n, 4) if n else math.nan,
        "mean_collision_speed_mps": round(float(np.mean(speeds)), 3) if speeds else None,
        "success_ci": [round(v, 4) for v in wilson_interval(k["success"], n)] if n else None,
    }


def _parse(names: str, known: list[str], what: str) -> list[str]:
    if names.strip() == "all":
        return list(known)
    out = [s.strip() for s in names.split(",") if s.strip()]
    bad = [s for s in out if s not in known]
    if bad:
        raise ConfigError(f"unknown {what} {bad}; known: {', '.join(known)}")
    if not out:
        raise ConfigError(f"no {what} given")
    return out


def run_matrix(
    controllers: str = "all",
    faults: str = "all",
    episodes: int = 20,
    seed: int = 0,
    kinds: str = "corridor,office,hall",
    safety: bool = False,
    workers: int = 1,
    out: Path | None = None,
    config: dict | None = None,
    progress=None,
    backend: str = "local",
    ray_address: str | None = None,
    bar: bool = False,
) -> dict:
    """Run the matrix; returns ``{"cells": [...], "settings": {...}}``. ``config``: ILEvalConfig fields.

    Every episode of every cell is one task of :func:`lidarnav.eval.runner.run_tasks` (``backend`` "local" or
    "ray", ``ray_address``; the same records either way), all in one run so the workers stay busy across cells;
    ``bar`` shows its progress bar with ETA. With ``out``, a finished cell is saved as ``cells/C__F.json`` and
    the episodes of unfinished cells go to ``cells/matrix.partial.jsonl`` as they finish: a rerun skips both.
    ``progress(cell, wall_s)`` is called as each cell completes."""
    from lidarnav.eval.il_eval import ILEvalConfig, build_controller, make_episodes, resolve_controller, run_il_task
    from lidarnav.eval.runner import run_tasks
    from lidarnav.sim.faults import FAULTS

    table = fault_controllers()
    ctrl_names = _parse(controllers, list(table), "controllers")
    fault_list = _parse(faults, list(FAULTS), "faults")
    kind_list = [k.strip() for k in kinds.split(",") if k.strip()]
    base = dict(config or {})
    import dataclasses

    known = {f.name for f in dataclasses.fields(ILEvalConfig)}
    bad = sorted(set(base) - known - {"realism"})
    if bad or "fault" in base or "safety" in base:
        raise ConfigError(f"eval faults: unknown or reserved ILEvalConfig field(s) {bad or ['fault/safety']}")
    if base.get("realism") is False:
        raise ConfigError("eval faults runs with the realism layer on (latency and slip faults act through it)")
    base["realism"] = True
    eps = make_episodes(kind_list, episodes, seed, ILEvalConfig(**base))
    cells: list[dict] = []
    cell_dir = Path(out) / "cells" if out is not None else None
    t0 = time.perf_counter()
    pending: dict[int, dict] = {}  # cell index -> what its episodes need once they are done
    tasks: list[dict] = []
    built: set = set()
    for fname in fault_list:
        flt = FAULTS[fname]
        for cname in ctrl_names:
            cell = {"controller": cname, "fault": fname, "safety": safety}
            if not applies(flt):
                cells.append({**cell, "applies": False, "episodes": 0, "success": None, "collision": None})
                continue
            cfg, ctl, mdl = cell_config(table, cname, fname, base, safety)
            done = cell_dir / f"{cname}__{fname}.json" if cell_dir is not None else None
            if done is not None and done.exists():
                saved = json.loads(done.read_text())
                if saved.get("settings") == _cell_settings(cfg, eps, seed, kinds):
                    cells.append({**cell, "applies": True, **cell_summary(saved["records"])})
                    continue
            ctl = resolve_controller(ctl, mdl)
            c = asdict(ILEvalConfig(**cfg))
            if (ctl, mdl, c["robot"]) not in built:  # a bad model fails before any episode runs
                build_controller(ctl, mdl, c["robot"])
                built.add((ctl, mdl, c["robot"]))
            pending[len(cells)] = {"cell": cell, "cfg": cfg, "done": done, "records": {}}
            cells.append(cell)
            tasks += [cell_task(cname, fname, ep, ctl, mdl, c, len(cells) - 1) for ep in eps]

    by_key = {t["key"]: t["cell"] for t in tasks}

    def collect(rec: dict) -> None:
        i = by_key[rec["task"]]
        p = pending[i]
        p["records"][rec["task"]] = rec
        if len(p["records"]) < len(eps):
            return
        recs = sorted(p["records"].values(), key=lambda r: r["episode"])
        if p["done"] is not None:
            atomic_write_text(p["done"], json.dumps({"settings": _cell_settings(p["cfg"], eps, seed, kinds),
                                                     "records": recs}))
        cells[i] = {**p["cell"], "applies": True, **cell_summary(recs)}
        if progress is not None:
            progress(cells[i], time.perf_counter() - t0)

    side = None
    if cell_dir is not None and tasks:
        cell_dir.mkdir(parents=True, exist_ok=True)
        side = cell_dir / "matrix.partial.jsonl"
    seen: set = set()

    def on_record(rec: dict, n_done: int, total: int) -> None:
        seen.add(rec["task"])
        collect(rec)

    if tasks:
        recs = run_tasks(tasks, run_il_task, backend=backend, workers=int(workers), ray_address=ray_address,
                         record_file=side, header={"evaluation": "faults"}, progress=bar, desc="fault episodes",
                         on_record=on_record)
        for rec in recs:  # the ones resumed from the sidecar
            if rec["task"] not in seen:
                collect(rec)
        if side is not None:
            from lidarnav.eval.records import discard

            discard(side)
    res = {
        "cells": cells,
        "settings": {
            "controllers": ctrl_names,
            "faults": fault_list,
            "episodes": episodes,
            "seed": seed,
            "kinds": kind_list,
            "safety": safety,
            "config": asdict(ILEvalConfig(**base)),
            "map": "sensed (classic navigator); none (learned, mapless)",
            "localization": base.get("localization", "scan_matching"),
            "realism": True,
        },
        "wall_s": round(time.perf_counter() - t0, 1),
    }
    if out is not None:
        write_outputs(res, Path(out))
    return res


def cell_config(table: dict, cname: str, fname: str, base: dict, safety: bool) -> tuple[dict, str, str | None]:
    """``(ILEvalConfig fields, il_eval controller, model)`` of one cell: ``base`` with the fault and the monitor,
    the classic navigator's local controller or the learned model (``table``: :func:`fault_controllers`)."""
    kind, model = table[cname]
    cfg = dict(base, fault=fname, safety=safety)
    if kind == "classic":
        cfg["classic_controller"] = model
        return cfg, "classic", None
    return cfg, "auto", model


def cell_task(cname: str, fname: str, ep, ctl: str, mdl: str | None, config: dict, cell: int = 0) -> dict:
    """The runner task of one episode of a cell (``config``: the cell's full ILEvalConfig as a dict); its
    ``key`` is ``CONTROLLER/FAULT/EPISODE``."""
    return {"key": f"{cname}/{fname}/{ep.index}", "cell": cell, "episode": asdict(ep), "controller": ctl,
            "model": mdl, "params": {}, "config": config}


def _cell_settings(cfg: dict, eps, seed: int, kinds: str) -> dict:
    return json.loads(json.dumps({"config": cfg, "episodes": len(eps), "seed": seed, "kinds": kinds,
                                  "worlds": [int(e.world_seed) for e in eps]}))


def matrix_table(res: dict, key: str = "success") -> str:
    cells = res["cells"]
    ctrls = list(dict.fromkeys(c["controller"] for c in cells))
    faults = list(dict.fromkeys(c["fault"] for c in cells))
    by = {(c["controller"], c["fault"]): c for c in cells}
    w = max(len(f) for f in faults) + 2
    head = "fault".ljust(w) + "".join(c[:18].rjust(20) for c in ctrls)
    lines = [f"{key} / collision (episodes per cell: {res['settings']['episodes']}, safety "
             f"{'on' if res['settings']['safety'] else 'off'})", head]
    for f in faults:
        row = f.ljust(w)
        for c in ctrls:
            cell = by.get((c, f))
            if cell is None or not cell.get("applies", True):
                row += "n/a".rjust(20)
            else:
                row += f"{cell['success']:.2f} / {cell['collision']:.2f}".rjust(20)
        lines.append(row)
    return "\n".join(lines)


def write_outputs(res: dict, out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "faults.json", json.dumps(res, indent=1))
    buf = io.StringIO()
    cols = ["controller", "fault", "safety", "applies", "episodes", "success", "collision", "timeout", "stopped",
            "mean_collision_speed_mps"]
    wr = csv.DictWriter(buf, fieldnames=cols, extrasaction="ignore")
    wr.writeheader()
    for c in res["cells"]:
        wr.writerow(c)
    atomic_write_text(out / "faults.csv", buf.getvalue())
    atomic_write_bytes(out / "faults.png", heatmap_png(res))


def heatmap_png(res: dict) -> bytes:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cells = res["cells"]
    ctrls = list(dict.fromkeys(c["controller"] for c in cells))
    faults = list(dict.fromkeys(c["fault"] for c in cells))
    by = {(c["controller"], c["fault"]): c for c in cells}
    fig, axes = plt.subplots(1, 2, figsize=(2.2 + 1.3 * len(ctrls) * 2, 1.2 + 0.32 * len(faults)), squeeze=False)
    for ax, key, cmap in ((axes[0, 0], "success", "RdYlGn"), (axes[0, 1], "collision", "RdYlGn_r")):
        m = np.full((len(faults), len(ctrls)), np.nan)
        for i, f in enumerate(faults):
            for j, c in enumerate(ctrls):
                cell = by.get((c, f))
                if cell is not None and cell.get("applies", True) and cell.get(key) is not None:
                    m[i, j] = cell[key]
        ax.imshow(m, cmap=cmap, vmin=0, vmax=1, aspect="auto")
        for i in range(len(faults)):
            for j in range(len(ctrls)):
                ax.text(j, i, "n/a" if np.isnan(m[i, j]) else f"{m[i, j]:.2f}", ha="center", va="center", fontsize=7)
        ax.set_xticks(range(len(ctrls)), ctrls, rotation=30, ha="right", fontsize=7)
        ax.set_yticks(range(len(faults)), faults, fontsize=7)
        ax.set_title(f"{key} ({res['settings']['episodes']} episodes per cell, safety "
                     f"{'on' if res['settings']['safety'] else 'off'})", fontsize=8)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return buf.getvalue()
