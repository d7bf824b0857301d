"""Record a navigation mission as a ROS 2 bag: :func:`attach` hooks a :class:`RunRecorder` to a
:class:`~lidarnav.navigation.navigator.Navigator`, :func:`record_mission` runs ``lidarnav navigate``'s mission with
it (``lidarnav record``).

The hook wraps three of the navigator's own calls on that one instance — ``sim.step`` (the command issued and the
step's observation), ``sense`` (called once at the reset and once after every step, when the pose estimate for the
new time is known) and ``plan`` (each new global path) — and records what they saw; the mission itself is unchanged
(the recorder reads its own IMU and camera with their own generators, so the robot's sensors draw the same noise).
Per step: /scan, /odom, /ground_truth/odom, /tf, /imu, /cmd_vel (at the time the command is issued); the 3D sweep
(/points) every ``cloud_every`` steps, the camera (/camera/image_raw + camera_info) every ``camera_every`` steps,
the robot's costmap (/map, Nav2 cost translation) whenever it changed, at most every ``map_period`` s; /plan after
each successful (re)plan.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

from lidarnav.io import ros2_msgs as M
from lidarnav.io.ros2bag import TOPICS, BagWriter, RunRecorder


@dataclasses.dataclass
class RecordConfig:
    cloud_every: int = 5  # steps between recorded 3D sweeps (the VLP-16 sweep is ~0.5 MB)
    camera: bool = True
    camera_every: int = 5  # steps between camera frames
    imu: bool = True
    map_period: float = 1.0  # s: the costmap at most this often
    seed: int = 0  # the recorder's own IMU / camera noise


class _Hook:
    def __init__(self, nav, rec: RunRecorder, cfg: RecordConfig) -> None:
        from lidarnav.sensors import Camera, Imu
        from lidarnav.sensors.proprio import ImuConfig

        self.nav, self.rec, self.cfg = nav, rec, cfg
        self.imu = Imu(ImuConfig(seed=cfg.seed + 11)) if cfg.imu else None
        self.camera = Camera(seed=cfg.seed + 12) if cfg.camera else None
        self.k = 0
        self._obs: dict = {}
        self._map_key = None
        self._map_t = -math.inf
        self.last_sweep = None
        sim = nav.sim
        self._reset, self._step, self._sense, self._plan = sim.reset, sim.step, nav.sense, nav.plan
        sim.reset, sim.step, nav.sense, nav.plan = self.reset, self.step, self.sense, self.plan

    def reset(self, *a, **kw):
        obs = self._reset(*a, **kw)
        self._obs = obs
        self.k = 0
        if self.imu is not None:
            self.imu.reset()
        if self.camera is not None:
            self.camera.reset()
        return obs

    def step(self, command):
        self.rec.step(float(self.nav.sim.state.t), command=command)
        res = self._step(command)
        self._obs = res.observation
        return res

    def plan(self, start_xy, goal):
        r = self._plan(start_xy, goal)
        if r.success and r.path is not None:
            self.rec.step(float(self.nav.sim.state.t), path=r.path)
        return r

    def sense(self, scan, reset: bool = False, cloud=None, **more):  # more: what the navigator adds (depth, ...)
        out = self._sense(scan, reset=reset, cloud=cloud, **more)
        nav, c = self.nav, self.cfg
        sim = nav.sim
        st = sim.state
        t = float(st.t)
        sweep = cloud
        self.last_sweep = sweep
        kw: dict = {"scan": scan, "pose": nav.pose_estimate(), "true_pose": (st.x, st.y, st.theta, st.v, st.omega)}
        od = self._obs.get("odom") if isinstance(self._obs, dict) else None
        if od is not None:
            kw["odom"] = od
        if sweep is not None and self.k % max(c.cloud_every, 1) == 0:
            kw["cloud"] = sweep.cloud
        if self.imu is not None:
            kw["imu"] = self.imu.read(sim.packed, 0, st)
        if self.camera is not None and self.k % max(c.camera_every, 1) == 0:
            kw["image"] = self.camera.read(sim.packed, 0, st)
        cm = nav.costmap
        if cm is not None and t - self._map_t >= c.map_period - 1e-9:
            key = (id(cm), getattr(cm, "revision", 0))
            if key != self._map_key:
                kw["costmap"] = cm
                self._map_key, self._map_t = key, t
        self.rec.step(t, **kw)
        self.k += 1
        return out


class _CloudFeed:
    """A learned controller under the navigator: its observation gets the latest 3D sweep in ``extra["cloud"]``
    (the navigator's own observation carries only the 2D scan)."""

    def __init__(self, inner, hook: _Hook) -> None:
        self.inner, self.hook = inner, hook

    def reset(self) -> None:
        self.inner.reset()

    def act(self, observation, goal):
        sw = self.hook.last_sweep
        if sw is not None:
            age = max(0.0, float(observation.t) - float(sw.t))
            observation = dataclasses.replace(observation, extra={**observation.extra, "cloud": sw.cloud,
                                                                  "cloud_age": age})
        return self.inner.act(observation, goal)


def mounts_of(nav, camera=None) -> dict:
    from lidarnav.sensors.base import Mount

    m = {M.LASER: nav.lidar.mount, M.IMU: Mount(0.0, 0.0, 0.0, 0.0)}
    if nav.lidar3d is not None:
        m[M.LIDAR3D] = nav.lidar3d.mount
    if camera is not None:
        m[M.CAMERA] = camera.mount
    return m


def attach(nav, writer: BagWriter, config: RecordConfig | None = None) -> _Hook:
    """Hook a recorder writing to ``writer`` into ``nav`` (before ``nav.run``); returns the hook."""
    cfg = config or RecordConfig()
    rec = RunRecorder(writer)
    hook = _Hook(nav, rec, cfg)
    rec.mounts = mounts_of(nav, hook.camera)
    if hook.camera is not None:
        rec.camera_k = hook.camera.intrinsics()
    if getattr(nav.config, "controller", "").startswith("il-"):
        nav.controller = _CloudFeed(nav.controller, hook)
    return hook


def record_mission(out, world: str = "office", seed: int = 0, controller: str = "dwa", model: str | None = None,
                   planner: str = "astar", robot: str = "p3dx", localization: str = "scan_matching",
                   map_source: str = "sensed", time_limit: float | None = None, ideal: bool = False,
                   lidar3d: bool | None = None, storage: str | None = None,
                   config: RecordConfig | None = None, goal=None, start=None, foxglove_port: int | None = None,
                   realtime: bool = True, on_live=None) -> dict:
    """Run ``lidarnav navigate``'s mission (world kind or file, its start and goal) and record it to ``out``.
    Returns ``{"messages", "topics": {topic: {"type", "count"}}, "out", "storage", **the mission record}``.

    ``foxglove_port``: also stream every message live to Foxglove on 127.0.0.1 at that port (0: a free one;
    :mod:`lidarnav.io.foxglove_live`), paced to the simulated clock when ``realtime``; ``on_live(port)`` is called
    once the server listens, before the mission starts."""
    from lidarnav.cli import _load_world
    from lidarnav.navigation.navigator import Navigator, NavigatorConfig
    from lidarnav.planning.base import Goal
    from lidarnav.robot import preset

    scene = _load_world(world, seed)
    g = list(goal) if goal is not None else list(scene.goal.center) if scene.goal else None
    if g is None or len(g) not in (2, 3):
        raise ValueError("a goal X,Y[,YAW] is required for a world without a goal region")
    if start is not None:
        st = tuple(float(v) for v in start)
    elif scene.start is not None:
        st = (*scene.start.center, scene.start_yaw or 0.0)
    else:
        raise ValueError("a start X,Y,YAW is required for a world without a start region")
    gl = Goal(g[0], g[1], g[2] if len(g) == 3 else None)
    learned = controller.startswith("il-")
    if lidar3d is None:
        lidar3d = learned or preset(robot).lidar_mount[2] > NavigatorConfig.lidar_height + 0.1
    params: dict = {}
    if learned:
        import lidarnav.learning.il_controller  # noqa: F401  (registers il-cnn, il-pfeiffer)

        params = {"threads": 1, **({"model": str(model)} if model else {})}
    cfg = NavigatorConfig(planner=planner.replace("-", "_"), controller=controller, controller_params=params,
                          localization=localization, map=map_source, realism=not ideal, time_limit=time_limit,
                          lidar3d=lidar3d)
    static = unknown = None
    if map_source == "given":
        from lidarnav.navigation.costmap_layers import given_map

        h = preset(robot).height
        static, unknown = given_map(scene, cfg.costmap_resolution, (scene.ground_z + 0.02, scene.ground_z + h))
    nav = Navigator(scene, robot, cfg, seed, static_map=static, static_unknown=unknown)
    rc = config or RecordConfig(seed=seed)
    live = None
    if foxglove_port is not None:
        from lidarnav.io.foxglove_live import LiveView

        live = LiveView(foxglove_port, realtime=realtime)
        live.advertise(dict(TOPICS.values()))
        port = live.port
        if on_live is not None:
            on_live(port)
    try:
        with BagWriter(out, storage) as w:
            if live is not None:
                from lidarnav.io.foxglove_live import Tee

                attach(nav, Tee(w, live), rc)
            else:
                attach(nav, w, rc)
            res = nav.run(st, gl)
            counts, types = dict(w.counts), dict(w.types)
    finally:
        if live is not None:
            live.close()
    extra = {"foxglove": {"host": "127.0.0.1", "port": port}} if live is not None else {}
    return {
        **extra,
        "messages": sum(counts.values()),
        "topics": {k: {"type": types[k], "count": counts[k]} for k in sorted(counts)},
        "out": str(Path(out)),
        "storage": w.storage,
        "world": scene.name or world,
        "seed": seed,
        "goal": g,
        "start": list(st),
        "controller": controller,
        "model": model,
        "planner": planner,
        "realism": not ideal,
        **res.to_dict(),
    }


__all__ = ["RecordConfig", "attach", "mounts_of", "record_mission"]
