"""What a robot touched in a replayed ``lidarnav eval faults`` episode, and what the collision monitor saw before.

    python benchmarks/fault_contact.py out/dev800/degraded_faults il-cnn-memory/lidar_blackout/4 [--steps 12]

Replays the episode (``replay_fault_episodes.replay``: the run's own settings, this checkout's code) with the
simulator's steps and the monitor's judged points logged; prints the solid of the first contact (name, material,
height, footprint), then for the last ``--steps`` control steps the true pose, speed and command and the monitor's
nearest point (base frame) with its gap to the footprint and the margin in force. A diagnosis aid (issue 23, session
23's lidar_blackout contacts); nothing is tuned on it. The last line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402
import replay_fault_episodes as rfe  # noqa: E402


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run", type=Path, help="an `eval faults --out` folder")
    ap.add_argument("key", help="CONTROLLER/FAULT/EPISODE")
    ap.add_argument("--steps", type=int, default=12)
    args = ap.parse_args(argv)
    from lidarnav.navigation import safety
    from lidarnav.sim import simulator as simmod

    recs, st = rfe.stored_records(args.run)
    if args.key not in recs:
        raise SystemExit(f"{args.key}: not in {args.run}")
    cfg, monitored, kinds = rfe.replay_settings(st)
    steps, judged, sims = [], [], []
    step0, judge0 = simmod.Simulator.step, safety.CollisionMonitor._judge

    def step(self, cmd):
        if not sims or sims[-1] is not self:
            sims.append(self)
        res = step0(self, cmd)
        s = self.state
        c = cmd if isinstance(cmd, tuple) else (cmd.v, cmd.omega)
        steps.append({"t": round(float(s.t), 2), "pose": [round(float(s.x), 3), round(float(s.y), 3),
                      round(float(s.theta), 3)], "v": round(float(s.v), 3),
                      "command": [round(float(c[0]), 3), round(float(c[1]), 3)]})
        return res

    def judge(self, command, pts, mv, mw, degraded):
        gaps = self._gap(pts) if len(pts) else np.empty(0)
        i = int(np.argmin(gaps)) if len(gaps) else -1
        judged.append({"gap": round(float(gaps[i]), 3) if i >= 0 else math.inf,
                       "nearest": pts[i].round(3).tolist() if i >= 0 else None, "margin": self.margin,
                       "degraded": bool(degraded)})
        return judge0(self, command, pts, mv, mw, degraded)

    simmod.Simulator.step, safety.CollisionMonitor._judge = step, judge
    try:
        rec = rfe.replay(args.key, int(st["seed"]), int(st["episodes"]), kinds, cfg, monitored)
    finally:
        simmod.Simulator.step, safety.CollisionMonitor._judge = step0, judge0
    out = {"key": args.key, "outcome": rec["outcome"], "time_s": rec.get("time_s"), "solid": None}
    hit = [e for e in sims[-1].events if e.kind == "collision"] if sims else []
    if hit:
        so = sims[-1].scene.solids[hit[0].info["solid"]]
        out["solid"] = {"name": so.name, "kind": so.kind, "material": so.material, "z": [so.z_min, so.z_max],
                        "vertices": None if so.vertices is None else np.asarray(so.vertices).round(3).tolist(),
                        "center": so.center, "radius": so.radius}
    print(f"{args.key}: {out['outcome']} at {out['time_s']} s; touched: {out['solid']}")
    for s, j in zip(steps[-args.steps:], judged[-args.steps:], strict=False):
        print("   ", json.dumps(s), json.dumps(j))
    out["last_steps"] = steps[-args.steps:]
    out["last_judged"] = judged[-args.steps:]
    print(json.dumps(out))
    return out


if __name__ == "__main__":
    main()
