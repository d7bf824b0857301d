"""Navigation benchmark (one command): ``python benchmarks/bench_navigation.py [--quick] [--full]``.

1. **Real-time factor** of the whole Navigator loop — localisation, A* re-planning at 1 Hz on the static
   costmap, the DWA at 10 Hz on the 360-beam scan, the simulator step with its LiDAR cast and the clearance
   check — in generated office and warehouse worlds, from each world's start to its goal with the default
   :class:`~lidarnav.navigation.navigator.NavigatorConfig`. RTF = simulated seconds / wall seconds over all
   missions (target >= 50). The per-step time is split into the controller, the planner and the rest
   (simulator, sensors, bookkeeping). A short mission in an empty room runs first so that loading the numba
   kernels is not timed.
2. **Repeatability** (paper 004 §5, :mod:`lidarnav.eval.repeatability`): the two-point test (targets
   (3, 3, π), (6, 6, π), (9, 9, π) from (0, 0, 0), noisy wheel odometry as the localisation, xy / yaw
   tolerance 0.05 m / 0.05 rad) with 3 runs per target, and the multi-point test with 1 run per path;
   ``--full`` runs the paper's 50 per target and 5 per path; ``--localization ground_truth`` measures the
   controller alone.

Prints tables, then one JSON object as the last line.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from dataclasses import asdict

from lidarnav.eval.repeatability import format_table, multi_point_runs, open_room, summarize, two_point_runs
from lidarnav.navigation.navigator import Navigator, NavigatorConfig
from lidarnav.planning.base import Goal
from lidarnav.world import generators

TARGET_RTF = 50.0


def cpu_name() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def warm_up(config: NavigatorConfig) -> None:
    nav = Navigator(open_room(6.0), "p3dx", config)
    nav.run((1.5, 1.5, 0.0), Goal(4.5, 4.0))


def mission(kind: str, seed: int, config: NavigatorConfig) -> dict:
    scene = generators.generate(kind, seed)
    nav = Navigator(scene, "p3dx", config, seed=seed)
    start = (*scene.start.center, scene.start_yaw or 0.0)
    res = nav.run(start, Goal(*scene.goal.center))
    steps = max(1, int(round(res.time_s / config.dt)))
    ctrl_s = res.control_ms_mean * 1e-3 * steps
    plan_s = res.planning_ms_mean * 1e-3 * res.replans
    return {
        "world": f"{kind}_{seed}",
        "success": res.success,
        "reason": res.reason,
        "sim_s": round(res.time_s, 2),
        "wall_s": round(res.wall_s, 3),
        "rtf": round(res.time_s / max(res.wall_s, 1e-9), 1),
        "steps": steps,
        "step_ms": round(1e3 * res.wall_s / steps, 3),
        "control_ms": round(res.control_ms_mean, 3),
        "plan_ms": round(res.planning_ms_mean, 3),
        "replans": res.replans,
        "control_share": round(ctrl_s / max(res.wall_s, 1e-9), 3),
        "plan_share": round(plan_s / max(res.wall_s, 1e-9), 3),
        "path_m": round(res.path_length_m, 2),
    }


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="one office and one warehouse world")
    ap.add_argument("--full", action="store_true", help="repeatability with 50 runs per target, 5 per path")
    ap.add_argument("--controller-params", default="{}", help="JSON dict of DWAConfig fields for the RTF part")
    ap.add_argument(
        "--localization",
        default="odometry",
        choices=("odometry", "ground_truth"),
        help="localisation source of the repeatability part",
    )
    ap.add_argument("--no-repeatability", action="store_true")
    args = ap.parse_args(argv)
    params = json.loads(args.controller_params)
    config = NavigatorConfig(controller_params=params)
    warm_up(config)

    seeds = (0,) if args.quick else (0, 1, 2)
    rows = [mission(kind, s, config) for kind in ("office", "warehouse") for s in seeds]
    sim_s = sum(r["sim_s"] for r in rows)
    wall_s = sum(r["wall_s"] for r in rows)
    rtf = sim_s / max(wall_s, 1e-9)
    print(
        f"Navigator loop: control {1 / config.dt:g} Hz, re-planning {1 / config.replan_period:g} Hz, p3dx, "
        f"{config.lidar_beams}-beam LiDAR, planner {config.planner}, controller {config.controller} {params}"
    )
    head = (
        f"{'world':<13} {'ok':>3} {'sim s':>7} {'wall s':>7} {'RTF':>6} {'step ms':>8} {'ctrl ms':>8} "
        f"{'plan ms':>8} {'ctrl %':>7} {'plan %':>7}"
    )
    print(head)
    print("-" * len(head))
    for r in rows:
        print(
            f"{r['world']:<13} {'yes' if r['success'] else 'no':>3} {r['sim_s']:>7.1f} {r['wall_s']:>7.2f} "
            f"{r['rtf']:>6.1f} {r['step_ms']:>8.2f} {r['control_ms']:>8.2f} {r['plan_ms']:>8.2f} "
            f"{100 * r['control_share']:>6.1f}% {100 * r['plan_share']:>6.1f}%"
        )
    print(
        f"{'all':<13} {sum(r['success'] for r in rows):>3} {sim_s:>7.1f} {wall_s:>7.2f} {rtf:>6.1f}"
        f"   (target >= {TARGET_RTF:g}: {'met' if rtf >= TARGET_RTF else 'NOT met'})"
    )

    out: dict = {
        "benchmark": "navigation",
        "control_hz": 1 / config.dt,
        "replan_hz": 1 / config.replan_period,
        "controller_params": params,
        "rtf": round(rtf, 1),
        "target_rtf": TARGET_RTF,
        "rtf_met": rtf >= TARGET_RTF,
        "missions": rows,
    }
    if not args.no_repeatability:
        n2, nm = (50, 5) if args.full else (3, 1)
        t0 = time.perf_counter()
        loc = args.localization
        two = summarize(two_point_runs(n2, localization=loc))
        multi = summarize(multi_point_runs(nm, localization=loc))
        rep_wall = time.perf_counter() - t0
        print()
        print(format_table(two, f"two-point repeatability (localization={loc}), {n2} runs per target"))
        print()
        print(
            format_table(
                multi, f"multi-point repeatability (localization={loc}, carried along each path), {nm} runs per path"
            )
        )
        out["repeatability"] = {
            "localization": loc,
            "two_point_runs_per_target": n2,
            "multi_point_runs_per_path": nm,
            "two_point": [asdict(s) for s in two],
            "multi_point": [asdict(s) for s in multi],
            "wall_s": round(rep_wall, 1),
        }
    out["cpu"] = cpu_name()
    out["python"] = platform.python_version()
    print(json.dumps(out))
    return out


if __name__ == "__main__":
    main()
