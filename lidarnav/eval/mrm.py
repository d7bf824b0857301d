"""``lidarnav eval 3dmrm``: paper 001's mission — explore an unknown world and reach a goal — judged per decider.

Each episode: a generated world (``street`` by default: the Toronto-3D stand-in) from its start region to its goal
region; the robot knows only its sensors (the map it builds — planar scan and, with ``lidar3d``, the VLP-16 with the
line-fit ground segmentation — its scan-matching pose, the realism layer). What drives it (``decider``):

- ``normal`` | ``search`` | ``avoid``: one behaviour of :mod:`lidarnav.navigation.behaviours` all the way;
- ``oracle``: the labeller :func:`~lidarnav.navigation.behaviours.oracle_label` as decider — it looks at the true
  world, so this is a privileged upper bound, not a robot;
- ``dqn``: the deep-Q decision maker (:mod:`lidarnav.learning.rl.decision_dqn`, ``model``: its ``decision.pt``) on
  the robot's own features;
- ``frontier``: the classic frontier-exploration baseline (:class:`~lidarnav.navigation.frontier.FrontierNavigator`:
  nearest frontier + A* + DWA until the map knows a way to the goal).

Judged on the true world: success (the navigator's own arrival check, true position within tolerance), collision,
path length, time; coverage (:class:`~lidarnav.navigation.frontier.CoverageRecorder`: the share of the true
reachable area the robot's map knows, every second, and ``coverage_at`` fixed times — after the mission ends the
map stays as it was); the final map's obstacle and frontier precision / recall / F1 (Table 1's first two columns,
``obstacle_*`` / ``frontier_*``): with a 3D LiDAR the robot's whole map (planar + voxel layers + the pan-tilt frames)
against a noise-free map of the same sensors along the same drive at the true poses
(:mod:`lidarnav.eval.map_detection3d`), else, and always as ``planar_*``, its planar layer against a truth of planar
scans (:mod:`lidarnav.eval.map_detection`); ``detection_map`` says which — and the same around the robot in its
own frame every 10 s (``local_*``: :class:`~lidarnav.eval.map_detection.LocalDetectionRecorder`, the detector without
the pose estimate's drift, which the global score carries); and the **decision accuracy**: at every
decision the oracle's label is recorded beside the decider's choice (for the frontier baseline, whose target rule is
``search`` until the goal is known and ``normal`` after, those are its choices), and the accuracy is the share of
decisions equal to the label (Table 1's third column). Summary means are over episodes.
"""

from __future__ import annotations

import math
import time

import numpy as np

from lidarnav.errors import ConfigError

__all__ = ["DECIDERS", "evaluate_mrm", "mrm_task", "summarise_mrm"]

DECIDERS = ("normal", "search", "avoid", "oracle", "frontier", "dqn", "dnn", "rnn", "lstm")
COVERAGE_AT = (30.0, 60.0, 120.0, 240.0)  # s: coverage reported at these times of every run


def _time_limit(scene, robot) -> float:
    from lidarnav.learning.rl.explore import _route_length

    return 60.0 + 3.0 * _route_length(scene, robot) / 0.5


def mrm_task(spec: dict) -> dict:
    """Runner task: one episode of one decider (module-level, pickled by reference)."""
    from lidarnav.eval.map_detection import (
        PRF,
        DetectionConfig,
        LocalDetectionRecorder,
        planar_layer,
        record_local_detection,
        score_maps,
    )
    from lidarnav.navigation.behaviours import (
        BEHAVIOURS,
        BehaviourConfig,
        BehaviourNavigator,
        decision_features,
        oracle_label,
    )
    from lidarnav.navigation.frontier import CoverageRecorder, FrontierNavigator, record_coverage
    from lidarnav.navigation.navigator import NavigatorConfig
    from lidarnav.planning.base import Goal
    from lidarnav.robot import preset
    from lidarnav.world.generators import generate

    t0 = time.perf_counter()
    scene = generate(spec["kind"], int(spec["world_seed"]))
    robot = preset(spec["robot"])
    limit = _time_limit(scene, robot)
    extra = {"lidar3d": True, "ground_segmentation": True} if spec["lidar3d"] else {}
    if spec.get("pantilt"):
        extra["pantilt"] = True
    cfg = NavigatorConfig(controller="dwa", realism=spec["realism"], localization=spec["localization"],
                          time_limit=limit, progress_timeout=30.0, **extra)  # fmt: skip
    bc = BehaviourConfig(**spec.get("behaviour", {}))
    decider = spec["decider"]
    labels: list[tuple[str, str]] = []  # (choice, oracle label) per decision
    # per decision: [features vector, oracle label, choice, t, and the judge's true goal distance, coverage and
    # clearance] — the last four give an offline DQN its rewards (learning/rl/decision_offline.py)
    trace: list | None = [] if spec.get("trace") else None

    def _judge(n) -> list[float]:
        st = n.sim.state
        c = cov.coverage(n.sensed) if n.sensed is not None else 0.0
        return [round(float(st.t), 2), round(math.hypot(scene.goal.center[0] - st.x, scene.goal.center[1] - st.y), 4),
                round(float(c), 5), round(float(n.clearance_now()), 4)]  # fmt: skip

    if decider == "frontier":
        nav = FrontierNavigator(scene, robot, cfg, int(spec["seed"]), frontier=bc.frontier)
        plan = nav.plan
        state = {"next": 0.0}

        def plan_and_label(start_xy, goal):  # the judge labels the baseline's choices at the same period
            res = plan(start_xy, goal)
            t = float(nav.sim.state.t)
            if t >= state["next"] - 1e-9 and nav.target_log:
                choice = "search" if nav.target_log[-1][3] == "frontier" else "normal"
                labels.append((choice, oracle_label(nav, decision_features(nav, goal, bc), bc)))
                state["next"] = t + bc.decision_period
            return res

        nav.plan = plan_and_label
    else:
        holder: dict = {}

        learned = None
        if decider == "dqn":
            from lidarnav.learning.rl.decision_dqn import QDecider

            learned = QDecider(spec["model"])

        eps = float(spec.get("explore_eps", 0.0))
        rng = np.random.default_rng(int(spec["seed"]))
        if learned is None and decider in ("dnn", "rnn", "lstm"):
            from lidarnav.learning.decision_sup import SupervisedDecider

            learned = SupervisedDecider(spec["model"])

        def decide(f):
            label = oracle_label(holder["nav"], f, bc)
            choice = label if decider == "oracle" else (learned(f) if learned is not None else decider)
            if eps > 0 and rng.random() < eps:  # data collection: a random behaviour now and then (more states)
                choice = str(rng.choice(BEHAVIOURS))
            labels.append((choice, label))
            if trace is not None:
                trace.append([[round(float(x), 4) for x in f.vector()], label, choice, *_judge(holder["nav"])])
            return choice

        nav = BehaviourNavigator(scene, robot, cfg, int(spec["seed"]), decider=decide, behaviour=bc)
        holder["nav"] = nav
    start = (*scene.start.center, scene.start_yaw or 0.0)
    cov = CoverageRecorder(scene, robot, start[:2])
    record_coverage(nav, cov)
    dc = DetectionConfig()
    local = LocalDetectionRecorder(config=dc)
    record_local_detection(nav, local)
    goal = Goal(*scene.goal.center)
    aimer = nav.pantilt.aimer if nav.pantilt is not None else _aim_pantilt(nav, scene, goal, int(spec["seed"]))
    res = nav.run(start, goal)
    cov.sample(res.time_s, nav.sensed, force=True)
    xs, ys = (start[0], scene.goal.center[0]), (start[1], scene.goal.center[1])
    loc = local.score(scene, res.trajectory, nav.lidar, nav.sensed.config, (min(xs), min(ys), max(xs), max(ys)))
    s = score_maps(planar_layer(nav.sensed), local.truth, dc)  # the truth is planar: the planar layer is judged
    s3 = None
    if nav.lidar3d is not None:  # the whole 3D map (+ the pan-tilt frames) against a truth of the same sensors
        from lidarnav.eval.map_detection3d import truth_map_3d, whole_map

        # the planar truth just scored is extended in place (its scans are not cast again)
        t3 = truth_map_3d(scene, res.trajectory, nav, (min(xs), min(ys), max(xs), max(ys)), every=2,
                          frames=nav.pantilt.frame_log if nav.pantilt is not None else (),
                          planar=local.truth)  # fmt: skip
        s3 = score_maps(whole_map(nav.sensed), whole_map(t3), dc)
    outcome = "success" if res.success else ("collision" if res.collided else "timeout")
    acc = float(np.mean([a == b for a, b in labels])) if labels else None
    counts = {b: sum(a == b for a, _ in labels) for b in ("normal", "search", "avoid")}
    return {
        "outcome": outcome, "success": bool(res.success), "reason": res.reason, "kind": spec["kind"],
        "world_seed": int(spec["world_seed"]), "decider": decider, "time_s": round(res.time_s, 2),
        "time_limit_s": round(limit, 1), "path_length_m": round(res.path_length_m, 2),
        "goal_error_m": round(res.goal_error_m, 3), "estimate_error_m": round(res.estimate_error_m, 3),
        "coverage": cov.final, "coverage_at": {f"{t:g}": cov.at(t) for t in COVERAGE_AT},
        "coverage_series": [list(v) for v in cov.series], "coverage_area_m2": round(cov.area_m2, 1),
        "decisions": len(labels), "decision_accuracy": None if acc is None else round(acc, 4),
        "choices": counts, "labels": {b: sum(lb == b for _, lb in labels) for b in ("normal", "search", "avoid")},
        # the headline figures: the robot's whole map (planar + 3D voxel layers + pan-tilt frames) where it has a
        # 3D LiDAR, against the truth of the same sensors from the true poses; else its planar map
        **{f"{k}_{m}": (None if (s3 or s)[k][m] is None else round((s3 or s)[k][m], 4))
           for k in ("obstacle", "frontier") for m in PRF},
        "detection_map": "whole 3D map" if s3 is not None else "planar map",
        **{f"planar_{k}_{m}": (None if s[k][m] is None else round(s[k][m], 4)) for k in ("obstacle", "frontier")
           for m in PRF},
        **{f"local_{k}_{m}": (None if loc[k] is None or loc[k][m] is None else round(loc[k][m], 4))
           for k in ("obstacle", "frontier") for m in PRF},
        "local_snapshots": loc["snapshots"],
        **_aim_summary(aimer.log),
        **({"pantilt_frames": nav.pantilt.frames, "pantilt_points_marked": nav.pantilt.points_marked}
           if nav.pantilt is not None else {}),
        **({"trace": trace, "trace_end": _judge(nav)} if trace is not None else {}),
        "wall_s": round(time.perf_counter() - t0, 2),
    }  # fmt: skip


def _aim_pantilt(nav, scene, goal, seed: int):
    """The pan-tilt camera aimed at the navigator's current target (its frontier, else the goal) from the camera's
    landmark pose (:mod:`lidarnav.navigation.landmark_aim`; the street's poles are the landmarks) after each sensing
    step. Nothing reads its images yet, so it does not change the drive; its log goes into the record."""
    from lidarnav.navigation.landmark_aim import LandmarkAimer, scene_landmarks
    from lidarnav.sensors import PanTiltCamera

    aimer = LandmarkAimer(PanTiltCamera(), scene_landmarks(scene), seed=seed)

    def aim(n, reset: bool) -> None:
        target = n.current_frontier or (goal.x, goal.y)
        aimer.step(float(n.sim.state.t), n.sim.packed, n.sim.state, n.localizer.pose, target)

    nav.observers.append(aim)
    return aimer


def _aim_summary(log: list[dict]) -> dict:
    n = len(log)
    lm = [r for r in log if r["source"] == "landmarks"]
    return {"aims": n, "aim_from_landmarks": round(len(lm) / n, 4) if n else None,
            "aim_error_deg": round(float(np.mean([r["aim_error_deg"] for r in log])), 3) if n else None,
            "landmark_pose_error_m": round(float(np.mean([r["pose_error_m"] for r in lm])), 4) if lm else None}


def _mean(recs: list[dict], key: str):
    v = [r[key] for r in recs if r.get(key) is not None]
    return round(float(np.mean(v)), 4) if v else None


def summarise_mrm(recs: list[dict]) -> dict:
    n = len(recs)
    if n == 0:
        return {"episodes": 0}
    succ = [r for r in recs if r["outcome"] == "success"]
    return {
        "episodes": n,
        "success": round(sum(r["outcome"] == "success" for r in recs) / n, 4),
        "collision": round(sum(r["outcome"] == "collision" for r in recs) / n, 4),
        "decision_accuracy": _mean(recs, "decision_accuracy"),
        "frontier_f1": _mean(recs, "frontier_f1"),
        "obstacle_f1": _mean(recs, "obstacle_f1"),
        "local_frontier_f1": _mean(recs, "local_frontier_f1"),
        "local_obstacle_f1": _mean(recs, "local_obstacle_f1"),
        "planar_obstacle_f1": _mean(recs, "planar_obstacle_f1"),
        "planar_frontier_f1": _mean(recs, "planar_frontier_f1"),
        "detection_map": sorted({r.get("detection_map", "planar map") for r in recs}),
        "aim_error_deg": _mean(recs, "aim_error_deg"),
        "landmark_pose_error_m": _mean(recs, "landmark_pose_error_m"),
        "coverage": _mean(recs, "coverage"),
        "coverage_at": {k: round(float(np.mean([r["coverage_at"][k] for r in recs])), 4)
                        for k in recs[0]["coverage_at"]},
        "estimate_error_m": _mean(recs, "estimate_error_m"),
        "mean_path_m": round(float(np.mean([r["path_length_m"] for r in succ])), 2) if succ else None,
        "mean_time_s": round(float(np.mean([r["time_s"] for r in succ])), 2) if succ else None,
    }  # fmt: skip


def evaluate_mrm(decider: str, kinds: tuple[str, ...] = ("street",), episodes: int = 10, seed: int = 0,
                 workers: int = 1, robot: str = "p3dx", realism: bool = True, localization: str = "scan_matching",
                 lidar3d: bool = True, record_file=None, progress: bool = True, backend: str = "local",
                 ray_address: str | None = None, model=None, split: str = "test", trace: bool = False,
                 explore_eps: float = 0.0, pantilt: bool = False) -> tuple[dict, list[dict]]:  # fmt: skip
    """(summary, records) of ``episodes`` per kind on unseen worlds (evaluation seeds >= 10^9 of ``seed``), or with
    ``split="train"`` on training worlds (< 10^9: data collection for the supervised baselines). ``trace``: each
    record keeps its decisions' feature vectors, oracle labels and choices; ``explore_eps``: the share of decisions
    replaced by a random behaviour (seeded), to visit more states while collecting. ``pantilt``: the pan-tilt
    camera's frames go into the robot's 3D map (:mod:`lidarnav.navigation.pantilt_mapping`; needs ``lidar3d``);
    without it the camera is only aimed."""
    from lidarnav.eval.runner import run_tasks
    from lidarnav.learning.collect import eval_world_seed
    from lidarnav.world.generators import GENERATORS

    if decider not in DECIDERS:
        raise ConfigError(f"eval 3dmrm: --decider must be one of {', '.join(DECIDERS)}, got {decider!r}")
    bad = [k for k in kinds if k not in GENERATORS]
    if bad or not kinds:
        raise ConfigError(f"eval 3dmrm: unknown or no world kinds {bad or list(kinds)}; known: {sorted(GENERATORS)}")
    if not (isinstance(episodes, int) and episodes >= 1):
        raise ConfigError(f"eval 3dmrm: episodes must be an integer >= 1, got {episodes!r}")
    extra: dict = {}
    if split not in ("train", "test"):
        raise ConfigError(f"eval 3dmrm: split must be train or test, got {split!r}")
    if not (0.0 <= float(explore_eps) <= 1.0):
        raise ConfigError(f"eval 3dmrm: explore_eps must be in [0, 1], got {explore_eps!r}")
    if decider in ("dqn", "dnn", "rnn", "lstm"):
        if model is None:
            raise ConfigError(f"eval 3dmrm --decider {decider} needs --model (its trained weights file)")
        from pathlib import Path

        from lidarnav.learning.dataset import file_sha256

        if decider == "dqn":
            from lidarnav.learning.rl.decision_dqn import QDecider as load
        else:
            from lidarnav.learning.decision_sup import SupervisedDecider as load
        name = "decision.pt" if decider == "dqn" else "decider.pt"
        p = Path(model) / name if Path(model).is_dir() else Path(model)
        load(p)  # a wrong file fails before any episode runs
        extra = {"model": str(p), "weights_sha256": file_sha256(p)}
    if trace:
        extra["trace"] = True
    if explore_eps:
        extra["explore_eps"] = float(explore_eps)
    if pantilt:
        if not lidar3d:
            raise ConfigError("eval 3dmrm: the pan-tilt frames go into the 3D map: leave the VLP-16 on (no --planar)")
        extra["pantilt"] = True
    from lidarnav.learning.collect import world_seed

    def ws(i: int) -> int:
        return eval_world_seed(seed, i) if split == "test" else world_seed(seed, i, "train")

    specs = [{"key": f"3dmrm/{decider}/{k}/{ws(i)}", "decider": decider, "kind": k, **extra,
              "world_seed": ws(i), "seed": int(seed) * 1000 + i, "robot": robot,
              "realism": bool(realism), "localization": localization, "lidar3d": bool(lidar3d)}
             for k in kinds for i in range(episodes)]  # fmt: skip
    recs = run_tasks(specs, mrm_task, backend=backend, workers=workers, ray_address=ray_address,
                     record_file=record_file, progress=progress, desc=f"3dmrm {decider}",
                     header={"eval": "3dmrm", "version": 1})  # fmt: skip
    summary = summarise_mrm(recs)
    summary.update(decider=decider, kinds=list(kinds), seed=int(seed),
                   map="sensed (the robot's own)" + (", VLP-16 with ground segmentation" if lidar3d else ""),
                   localization=localization, realism=bool(realism),
                   privileged=decider == "oracle")  # fmt: skip
    return summary, recs
