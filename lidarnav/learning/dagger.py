"""DAgger for the controllers of paper 000: the learner drives, the expert labels every state it reaches.

Behaviour cloning from expert tours alone (:mod:`lidarnav.learning.expert`) trains on the states the expert
visits; once the learned controller drifts a little off them it sees inputs it was never taught and its errors
compound (Ross, Gordon & Bagnell 2011, "A reduction of imitation learning and structured prediction to no-regret
online learning"). DAgger closes the gap: drive with the current policy, ask the expert what it would have done in
each state, add those labels to the data, retrain, repeat.

A **DAgger tour** is an expert tour (same waypoints rule, A → … → F → A,
:func:`~lidarnav.learning.expert.sample_waypoints` with its own random stream) in which, at every 0.1 s step,

- the expert — the demonstrator's Navigator pieces: cost-aware A* on the static costmap, re-planned every
  ``replan_period`` s from the current pose, and its DWA on the expert's low planar scan — computes its command
  ``cmd`` from the current state (pose, twist, scan, path);
- the learner (an :class:`~lidarnav.learning.il_controller.ILController` on the paper-000 input of the same sweep,
  C_d from the ground-truth pose, as the expert's tours are trained) computes its own;
- the command executed (``cmd_exec``) is the expert's with probability ``beta`` and the learner's otherwise (the
  per-step mixture policy π_i = β π* + (1 − β) π̂ of the paper);
- the sample stores the sweep's 1080-point input, the 720-bin scan, C_d from ground truth and from drifting wheel
  odometry, ``cmd`` (the label) and ``cmd_exec`` — the same schema as an expert tour, plus ``cmd_exec``.

A leg ends at its stop (within ``xy_goal_tolerance``; the next leg starts at once, as in the expert's tours). When
the path still to drive has not shrunk by ``progress_distance`` in ``progress_timeout`` s the expert takes over for
``takeover_time`` s (at most ``max_takeovers`` times a leg), so one stall does not end the tour; it also takes over
for ``takeover_time`` s whenever the robot's clearance (bounding circle to the nearest obstacle) falls below
``safety_clearance``, so most of the learner's would-be collisions become expert-labelled recoveries. The tour ends
at a collision, when the leg's time limit ``time_base + time_per_m · distance`` runs out, at a stall after the last
takeover, or when the expert finds no path. Unlike an expert tour, the samples of the failing leg are **kept**: the
states before a learner's collision are exactly the ones it has to be taught.

World seeds come from the training range (``collect.world_seed`` with ``split="train"``), so DAgger never sees an
evaluation world. Everything is seeded: the same world, seed, model and config give the same arrays.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lidarnav.errors import ConfigError

__all__ = ["DaggerConfig", "record_dagger_tour"]


@dataclass(frozen=True)
class DaggerConfig:
    """``model``: the learner (weights path or shipped name); ``beta``: probability the expert's command is
    executed at a step. The rest bounds a tour (see the module docstring)."""

    model: str = "il-cnn-compact"
    beta: float = 0.0
    time_base: float = 20.0  # s: leg time limit = time_base + time_per_m * straight-line distance
    time_per_m: float = 4.0
    progress_distance: float = 0.3  # m
    progress_timeout: float = 8.0  # s
    replan_period: float = 1.0  # s
    takeover_time: float = 4.0  # s the expert drives after the learner made no progress
    max_takeovers: int = 3  # per leg; one more stall ends the tour
    safety_clearance: float | None = 0.15  # m: the expert also takes over when the clearance falls below this
    seed_stream: int = 11  # the tour's random stream: default_rng([world_seed, seed_stream])

    def __post_init__(self) -> None:
        if not (0.0 <= self.beta <= 1.0):
            raise ConfigError(f"DaggerConfig.beta must be in [0, 1], got {self.beta}")
        if self.takeover_time < 0 or self.max_takeovers < 0:
            raise ConfigError("DaggerConfig.takeover_time and max_takeovers must be >= 0")
        for name in ("progress_timeout", "replan_period"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"DaggerConfig.{name} must be > 0, got {getattr(self, name)}")
        if not (self.time_base >= 0 and self.time_per_m >= 0 and self.time_base + self.time_per_m > 0):
            raise ConfigError("DaggerConfig needs time_base, time_per_m >= 0 and not both 0")

    def to_dict(self) -> dict:
        """The config plus the learner's weights sha256 (what the manifest compares: a rerun with other
        weights must go to a new directory)."""
        from lidarnav.learning.il_controller import resolve_weights

        d = dataclasses.asdict(self)
        p = resolve_weights(self.model)
        d["model_sha256"] = hashlib.sha256(Path(p).read_bytes()).hexdigest()
        return d

    @classmethod
    def from_dict(cls, d: dict) -> DaggerConfig:
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - names - {"model_sha256"})
        if unknown:
            raise ConfigError(f"DaggerConfig: unknown field(s) {', '.join(unknown)}")
        return cls(**{k: v for k, v in d.items() if k in names})


class _Rows:
    def __init__(self) -> None:
        self.rows: dict[str, list] = {
            k: [] for k in ("cloud", "scan", "cmd", "cmd_exec", "pose_gt", "pose_odom", "t", "segment")
        }


def record_dagger_tour(kind: str, world_seed: int, expert=None, dagger: DaggerConfig | None = None, episode: int = 0):
    """Generate world ``kind``/``world_seed`` and drive one DAgger tour in it; returns a ``Tour``."""
    from lidarnav.learning.diversity import training_world, world_diversity_meta
    from lidarnav.learning.estimate import PoseEstimator
    from lidarnav.learning.expert import ExpertConfig, ExpertTourer, sample_waypoints, tour_stops
    from lidarnav.learning.il_controller import ILController, ILControllerConfig
    from lidarnav.navigation.navigator import _remaining
    from lidarnav.planning.base import Goal, Observation

    ec = expert if isinstance(expert, ExpertConfig) else ExpertConfig.from_dict(expert or {})
    dc = dagger or DaggerConfig()
    ws = int(world_seed)
    scene = training_world(kind, ws, ec)
    e = ExpertTourer(scene, ec, seed=ws % (2**31))
    learner = ILController(ILControllerConfig(model=dc.model, kind=None, robot=ec.robot, threads=1))
    rng = np.random.default_rng([ws, dc.seed_stream])
    stops = tour_stops(sample_waypoints(scene, e.robot, ec, rng))
    nav, sim = e.nav, e.sim
    sim.recorder = None
    sim.carry_twist = None
    yaw0 = math.atan2(stops[1, 1] - stops[0, 1], stops[1, 0] - stops[0, 0]) + float(rng.uniform(-0.5, 0.5))
    obs = sim.reset((float(stops[0, 0]), float(stops[0, 1]), yaw0))
    e.odom.reset()
    e.odom.read(sim.packed, 0, sim.state)
    estimator = PoseEstimator(ec.pose_estimate, e.lidar3d)
    odom_twist = (0.0, 0.0)
    nav.controller.reset()
    learner.reset()
    m = nav.lidar.mount
    mount = (m.x, m.y, m.yaw)
    R = _Rows()
    legs: list[dict] = []
    failure = None
    learner_steps = 0
    safety = 0
    for k in range(len(stops) - 1):
        gx, gy, gyaw = (float(v) for v in stops[k + 1])
        ctrl_goal = Goal(gx, gy, None, xy_tolerance=0.8 * ec.xy_goal_tolerance)
        l_goal = Goal(gx, gy, gyaw, xy_tolerance=ec.xy_goal_tolerance)
        st = sim.state
        t_leg = st.t
        limit = dc.time_base + dc.time_per_m * math.hypot(gx - st.x, gy - st.y)
        res = nav.plan((st.x, st.y), ctrl_goal)
        if not res.success:
            failure = f"leg {k}: no path ({res.reason})"
            legs.append({"segment": k, "success": False, "reason": "no path"})
            break
        path, last_plan = res.path, st.t
        best, best_t = math.inf, st.t
        expert_until, takeovers = -math.inf, 0
        reason = None
        while True:
            st = sim.state
            pose = (st.x, st.y, st.theta)
            if math.hypot(gx - st.x, gy - st.y) <= ec.xy_goal_tolerance:
                break
            if st.t - t_leg >= limit - 1e-9:
                reason = "time limit"
                break
            if st.t - last_plan >= dc.replan_period - 1e-9:
                r2 = nav.plan((st.x, st.y), ctrl_goal)
                last_plan = st.t
                if r2.success:
                    path = r2.path
            to_go = _remaining(path, pose)
            if to_go < best - dc.progress_distance:
                best, best_t = to_go, st.t
            if st.t - best_t > dc.progress_timeout:
                if takeovers >= dc.max_takeovers:
                    reason = "no progress"
                    break
                takeovers += 1
                expert_until, best_t = st.t + dc.takeover_time, st.t + dc.takeover_time
            if ec.max_steps is not None and len(R.rows["cmd"]) >= ec.max_steps:
                reason = "max_steps"
                break
            if dc.safety_clearance is not None and st.t >= expert_until and nav.clearance_now() < dc.safety_clearance:
                expert_until = st.t + dc.takeover_time
                safety += 1
            sweep = e.lidar3d.read(sim.packed, 0, st)
            pose_est = estimator.update(st.t, e.odom.pose, sweep, odom_twist)
            cloud = np.asarray(e.pipeline(sweep.cloud).xyz, np.float32)
            twist = (st.v, st.omega)
            a = nav.controller.act(Observation(st.t, pose, twist, obs["scan"], 0.0, mount, path), ctrl_goal)
            scan = e.scan_of(sweep.cloud)
            # the learner's target from the robot's estimate where the recipe trains on it, as eval il drives
            lpose = pose_est if ec.pose_estimate == "scan_matching" else pose
            b = learner.act(
                Observation(st.t, lpose, twist, None, 0.0, mount, None,
                            {"cloud": cloud, "cloud_preprocessed": True, "scan_bins": scan}),
                l_goal,
            )
            use_expert = bool(rng.random() < dc.beta) or st.t < expert_until
            ex = a if use_expert else b
            learner_steps += not use_expert
            rows = R.rows
            rows["cloud"].append(cloud)
            rows["scan"].append(scan)
            rows["cmd"].append((float(a.v), float(a.omega)))
            rows["cmd_exec"].append((float(ex.v), float(ex.omega)))
            rows["pose_gt"].append(pose)
            rows["pose_odom"].append(pose_est)
            rows["t"].append(st.t)
            rows["segment"].append(k)
            step = sim.step(ex)
            obs = step.observation
            odom_twist = tuple(float(v) for v in e.odom.read(sim.packed, 0, step.state).twist)
            if step.collided:
                reason = "collision"
                break
        legs.append(
            {
                "segment": k,
                "success": reason is None,
                "reason": reason or "stop reached",
                "time_s": round(sim.state.t - t_leg, 2),
                "takeovers": takeovers,
            }
        )
        if reason is not None:
            failure = f"leg {k}: {reason}"
            break
    n = len(R.rows["cmd"])
    arrays = e._arrays(R, stops, n)
    arrays["cmd_exec"] = np.asarray(R.rows["cmd_exec"], np.float32).reshape(-1, 2)
    arrays["episode"][:] = episode
    meta = {
        "world_name": scene.name,
        "tour_seed": [ws, dc.seed_stream],
        "stops": len(stops),
        "legs": legs,
        "legs_ok": sum(1 for leg in legs if leg["success"]),
        "closed": failure is None,
        "failure": failure,
        "expert": ec.to_dict(),
        "dagger": dc.to_dict(),
        "lidar_height_m": round(e.lidar_height, 4),
        "lidar_pitch_deg": round(e.lidar_pitch, 4),
        "pose_estimate": ec.pose_estimate,
        "max_speed_mps": round(e.max_speed, 4),
        **world_diversity_meta(scene),
        "learner_steps": int(learner_steps),
        "safety_takeovers": int(safety),
        "world_kind": kind,
        "world_seed": ws,
        "episode": int(episode),
    }
    from lidarnav.learning.expert import Tour

    return Tour(arrays, {"waypoints": stops, **meta})
