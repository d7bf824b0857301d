"""Replay finished episodes of a ``lidarnav eval faults`` run with the code checked out here, and compare records.

A code-equivalence check (issue 23): a faster kernel or a refactor must not change a judged drive. Each key
``CONTROLLER/FAULT/EPISODE`` of the run in ``DIR`` (its ``cells/*.json`` or ``cells/matrix.partial.jsonl``) is run
again from the run's own settings (seed, episodes per cell, kinds, monitor, ILEvalConfig fields), and every field of
the new record is compared with the stored one but for wall-clock fields. Nothing is tuned on it.

    python benchmarks/replay_fault_episodes.py out/judge/on810 classic-dwa/none/0 il-cnn-scan/none/3
    python benchmarks/replay_fault_episodes.py out/judge/on810 --sample 3      # three episodes of every finished cell
    python benchmarks/replay_fault_episodes.py out/judge/on810 KEY --monitor-log 25   # a collision's last 2.5 s

``--monitor-log N`` prints, for the last N control steps of each replayed episode, the command the collision monitor
got and the one it let through, the measured twist, its live and remembered points, the sources' valid returns and
the actions it took (a diagnosis of a collision with the monitor on).

Prints one line per key (SAME, or DIFF with the fields that differ) and a JSON summary as the last line.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict
from pathlib import Path

WALL_FIELDS = ("wall_s", "control_ms_mean", "task_sha256")


def stored_records(run: Path) -> tuple[dict, dict]:
    """``({key: record}, settings)`` of a faults run folder; settings from its finished cells (the same in all)."""
    recs: dict = {}
    settings: dict = {}
    import gzip

    cells = run / "cells"
    # a run's folder, or committed records (benchmarks/results/.../NAME/C__F.json.gz)
    for f in sorted(cells.glob("*__*.json")) or sorted(run.glob("*__*.json.gz")):
        d = json.loads(gzip.decompress(f.read_bytes()) if f.suffix == ".gz" else f.read_text())
        settings = settings or d["settings"]
        for r in d["records"]:
            recs[r["task"]] = r
    side = cells / "matrix.partial.jsonl"
    if side.exists():
        for line in side.read_text().splitlines():
            r = json.loads(line)
            if "task" in r:
                recs.setdefault(r["task"], r)
    return recs, settings


def replay_settings(settings: dict) -> tuple[dict, bool, str]:
    """A run's (ILEvalConfig fields but the per-cell ones, monitor on, kinds) from its cells' settings."""
    cfg = dict(settings.get("config") or {"realism": True})
    safety = bool(cfg.pop("safety", False))
    for k in ("fault", "classic_controller"):
        cfg.pop(k, None)
    return cfg, safety, settings.get("kinds", "corridor,office,hall")


def _cell_helpers():
    """``eval.faults``'s cell_config and cell_task; for a checkout older than them (PYTHONPATH=an older worktree, to
    compare two versions of the code), the same construction they replaced."""
    try:
        from lidarnav.eval.faults import cell_config, cell_task
    except ImportError:
        def cell_config(table, cname, fname, base, safety):
            kind, model = table[cname]
            cfg = dict(base, fault=fname, safety=safety)
            if kind == "classic":
                return {**cfg, "classic_controller": model}, "classic", None
            return cfg, "auto", model

        def cell_task(cname, fname, ep, ctl, mdl, config, cell=0):
            return {"key": f"{cname}/{fname}/{ep.index}", "cell": cell, "episode": asdict(ep), "controller": ctl,
                    "model": mdl, "params": {}, "config": config}
    return cell_config, cell_task


def replay(key: str, seed: int, episodes: int, kinds: str, base: dict, safety: bool) -> dict:
    from lidarnav.eval.faults import fault_controllers
    from lidarnav.eval.il_eval import ILEvalConfig, make_episodes, resolve_controller, run_il_task

    cell_config, cell_task = _cell_helpers()

    cname, fname, idx = key.rsplit("/", 2)
    eps = make_episodes([k for k in kinds.split(",") if k], episodes, seed, ILEvalConfig(**base))
    cfg, ctl, mdl = cell_config(fault_controllers(), cname, fname, base, safety)
    task = cell_task(cname, fname, eps[int(idx)], resolve_controller(ctl, mdl), mdl, asdict(ILEvalConfig(**cfg)))
    rec = run_il_task(task)
    rec["task"] = key
    return rec


def monitor_logging(log: list):
    """Wrap CollisionMonitor.filter to append one row per call to ``log``; returns the function that undoes it."""
    from lidarnav.navigation import safety

    orig = safety.CollisionMonitor.filter

    def filt(self, t, command, sources, twist=(0.0, 0.0), odom_pose=None, odom_pose2=None):
        before = dict(self.stats)
        out = orig(self, t, command, sources, twist, odom_pose, odom_pose2)
        live = [s for s in sources if s is not None]
        log.append({"t": round(float(t), 2), "in": (round(command.v, 3), round(command.omega, 3)),
                    "out": (round(out.v, 3), round(out.omega, 3)), "twist": tuple(round(float(x), 3) for x in twist),
                    "live_points": int(sum(len(s.points) for s in live)), "memory": int(len(self._memory)),
                    "memory2": int(len(getattr(self, "_memory2", ()))),
                    "valid": [int(s.valid_returns) for s in live],
                    "actions": {k: v - before.get(k, 0) for k, v in self.stats.items() if k != "steps"
                                and v - before.get(k, 0)}})
        return out

    safety.CollisionMonitor.filter = filt
    return lambda: setattr(safety.CollisionMonitor, "filter", orig)


def differences(a: dict, b: dict) -> list[str]:
    keys = (set(a) | set(b)) - set(WALL_FIELDS)
    return sorted(k for k in keys if a.get(k) != b.get(k))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run", type=Path, help="an `eval faults --out` folder")
    ap.add_argument("keys", nargs="*", help="CONTROLLER/FAULT/EPISODE")
    ap.add_argument("--sample", type=int, default=0, help="this many episodes of every finished cell (first ones)")
    ap.add_argument("--seed", type=int, help="the run's seed (default: from its cells)")
    ap.add_argument("--episodes", type=int, help="the run's episodes per cell (default: from its cells)")
    ap.add_argument("--monitor-log", type=int, default=0, help="print the monitor's last N steps of each episode")
    args = ap.parse_args(argv)
    recs, settings = stored_records(args.run)
    seed = args.seed if args.seed is not None else settings.get("seed")
    episodes = args.episodes if args.episodes is not None else settings.get("episodes")
    if seed is None or episodes is None:
        ap.error("no finished cell to read the seed and episodes from: give --seed and --episodes")
    cfg, safety, kinds = replay_settings(settings)
    keys = list(args.keys)
    if args.sample:
        cells: dict = {}
        for k in sorted(recs, key=lambda k: (k.rsplit("/", 1)[0], int(k.rsplit("/", 1)[1]))):
            cells.setdefault(k.rsplit("/", 1)[0], []).append(k)
        keys += [k for ks in cells.values() for k in ks[: args.sample]]
    same = diff = 0
    out = []
    for key in keys:
        if key not in recs:
            print(f"{key}: not in {args.run}", file=sys.stderr)
            return 2
        mlog: list = []
        undo = monitor_logging(mlog) if args.monitor_log else None
        try:
            new = replay(key, int(seed), int(episodes), kinds, cfg, safety)
        finally:
            if undo is not None:
                undo()
        for row in mlog[-args.monitor_log:] if args.monitor_log else []:
            print("   ", json.dumps(row))
        d = differences(recs[key], new)
        same += not d
        diff += bool(d)
        out.append({"key": key, "same": not d, "fields": d})
        print(f"{key}: " + ("SAME" if not d else "DIFF " + ", ".join(
            f"{f} {recs[key].get(f)!r} -> {new.get(f)!r}" for f in d[:6])), flush=True)
    print(json.dumps({"run": str(args.run), "seed": seed, "episodes_per_cell": episodes, "same": same, "diff": diff,
                      "keys": out}))
    return 0 if diff == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
