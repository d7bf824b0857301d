"""What the learned controller ran into: ``python benchmarks/diag_il_collisions.py RECORDS.json [...]``.

Takes ``lidarnav eval il --out`` files, rebuilds their episodes (``make_episodes`` with the file's seed, count and
kinds; each episode checked against its record), replays every collision episode with the model named in the
file (evaluation is deterministic: the replay must end in the same collision at the same time, or the script
stops), and reports for each collision the solid the robot touched (name, material, height) and how many LiDAR
returns that solid gave over the whole episode and in its last second — the model's 1080-point input is a random
sample of the same sweep, so an obstacle with no return at all was invisible to the controller (for instance a
low item inside the VLP-16's blind zone, nearer than (h_sensor - h_item) / tan 15°, from the start on; the
short-term memory only holds what was once seen). A return counts for a solid when it lies within ``--tol`` of
its footprint and height range. Prints a table per collision, one summary line per file and one JSON object as
the last line.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter
from pathlib import Path

import numpy as np

from lidarnav.eval.il_compare import load_eval
from lidarnav.eval.il_eval import ILEvalConfig, build_controller, make_episodes, run_episode
from lidarnav.geometry import se2_transform_points
from lidarnav.learning.memory import lidar_poses
from lidarnav.robot import preset
from lidarnav.sim.simulator import Simulator


class Recorder:
    """A controller wrapper that keeps every observation's pose and cloud (LiDAR frame)."""

    def __init__(self, inner):
        self.inner = inner
        self.steps: list[tuple[float, tuple, tuple, np.ndarray]] = []

    def reset(self) -> None:
        self.steps = []
        self.inner.reset()

    def act(self, observation, goal):
        xyz = np.asarray(observation.extra["cloud"].xyz, float)
        self.steps.append((observation.t, tuple(observation.pose), tuple(observation.lidar_mount), xyz))
        return self.inner.act(observation, goal)


def solid_distance(solid, xy: np.ndarray) -> np.ndarray:
    """Distance (≥ 0 outside, ≤ 0 inside; the max over the half-planes for convex polygons) of (K, 2) points
    from a solid's footprint."""
    if solid.kind == "circle":
        return np.hypot(xy[:, 0] - solid.center[0], xy[:, 1] - solid.center[1]) - solid.radius
    n, d = solid.halfplanes()
    return (xy @ n.T - d).max(axis=1)


def returns_on(solid, steps, sensor_z: float, tol: float) -> tuple[int, list[int]]:
    """Returns on ``solid`` per step (world frame: pose ⊕ mount, z + sensor height)."""
    per_step = []
    for _t, pose, mount, xyz in steps:
        xy = se2_transform_points(xyz[:, :2], lidar_poses(np.asarray([pose]), mount)[0])
        z = xyz[:, 2] + sensor_z
        near = (z >= solid.z_min - tol) & (z <= solid.z_max + tol)
        per_step.append(int(np.count_nonzero(solid_distance(solid, xy[near]) <= tol)) if near.any() else 0)
    return sum(per_step), per_step


def diagnose(path: Path, tol: float) -> dict:
    data = load_eval(path)
    summ, recs = data["summary"], data["records"]
    model = summ.get("model")
    if not model:
        raise SystemExit(f"{path}: no model in the summary")
    kinds: list[str] = []
    for r in recs:
        if r["kind"] in kinds:
            break
        kinds.append(r["kind"])
    cfg = ILEvalConfig(**{k: v for k, v in data["config"].items() if k in ILEvalConfig.__dataclass_fields__})
    eps = make_episodes(kinds, len(recs), int(summ["seed"]), cfg)
    for ep, r in zip(eps, recs, strict=True):
        if (ep.kind, ep.world_seed) != (r["kind"], r["world_seed"]):
            raise SystemExit(f"{path}: episode {r['episode']} does not rebuild ({ep.kind} {ep.world_seed})")
    ctl = Recorder(build_controller("il-cnn", model))
    robot = preset(cfg.robot)
    rows = []
    for ep, r in zip(eps, recs, strict=True):
        if r["outcome"] != "collision":
            continue
        scene = ep.scene()
        rec = run_episode(ep, ctl, cfg, scene=scene)
        if rec["outcome"] != "collision" or abs(rec["time_s"] - r["time_s"]) > 1e-6:
            raise SystemExit(f"{path}: episode {r['episode']} replayed as {rec['outcome']} at {rec['time_s']} s")
        sim = Simulator(scene, robot, {}, dt=cfg.dt, goal_tolerance=0.0)
        x, y, th = rec["final"]
        hit = sim.collides(x, y, th, margin=0.01)
        if hit < 0:
            raise SystemExit(f"{path}: episode {r['episode']}: no solid within 1 cm of the final pose")
        solid = scene.solids[hit]
        total, per = returns_on(solid, ctl.steps, robot.lidar_mount[2], tol)
        rows.append(
            {
                "episode": r["episode"],
                "kind": r["kind"],
                "world_seed": r["world_seed"],
                "time_s": r["time_s"],
                "solid": solid.name,
                "material": solid.material,
                "height_m": round(float(solid.z_max), 3),
                "returns_total": total,
                "returns_last_1s": sum(per[-10:]),
                "steps_with_returns": int(sum(1 for p in per if p)),
                "steps": len(per),
            }
        )
    never = [x for x in rows if x["returns_total"] == 0]
    return {
        "file": str(path),
        "model": model,
        "seed": summ["seed"],
        "episodes": len(recs),
        "collisions": len(rows),
        "never_returned": len(never),
        "never_returned_per_kind": dict(Counter(x["kind"] for x in never)),
        "collisions_per_material": dict(Counter(x["material"] for x in rows)),
        "never_returned_per_material": dict(Counter(x["material"] for x in never)),
        "rows": rows,
    }


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("records", nargs="+", type=Path)
    ap.add_argument("--tol", type=float, default=0.05, help="metres from a solid's footprint / height range")
    a = ap.parse_args(argv)
    out = [diagnose(p, a.tol) for p in a.records]
    for d in out:
        print(f"{d['file']}  ({d['model']}, seed {d['seed']}, {d['episodes']} episodes)")
        h = ("ep", "kind", "t s", "solid", "material", "h m", "returns", "last 1 s")
        print(f"  {h[0]:>4} {h[1]:<9} {h[2]:>5} {h[3]:<22} {h[4]:<10} {h[5]:>5} {h[6]:>7} {h[7]:>8}")
        for x in d["rows"]:
            print(
                f"  {x['episode']:>4} {x['kind']:<9} {x['time_s']:>5.1f} {x['solid'][:22]:<22} {x['material'][:10]:<10}"
                f" {x['height_m']:>5.2f} {x['returns_total']:>7} {x['returns_last_1s']:>8}"
            )
        print(f"  collisions {d['collisions']}, with a solid that gave no LiDAR return: {d['never_returned']}")
    total = {
        "collisions": sum(d["collisions"] for d in out),
        "never_returned": sum(d["never_returned"] for d in out),
        "files": [{k: v for k, v in d.items() if k != "rows"} for d in out],
        "rows": [dict(x, file=d["file"]) for d in out for x in d["rows"]],
    }
    print(json.dumps(total))
    return total


if __name__ == "__main__":
    sys.exit(0 if main() else 1)
