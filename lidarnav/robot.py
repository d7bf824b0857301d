"""Differential-drive (unicycle) kinematics with velocity and acceleration limits, wheel speeds,
footprints and robot presets (Pioneer P3-DX, Clearpath Jackal, TurtleBot3-like, paper 004's tracked crawler,
paper 001's omnidirectional mecanum base).

Wheel speeds (rad/s) relate to the body twist by v = r/2 (w_r + w_l), ω = r/L (w_r − w_l).

Tracked crawler (paper 004, eq. 6): a skid-steered track base turns about an instantaneous centre of rotation
farther out than its track gauge B suggests, because the tracks slip sideways. The paper writes the motion with a
*virtual* track spacing d_LR:

    r_c = v_c / ω_c = (v_l + v_r) d_LR / (2 (v_r − v_l)),   i.e.  v = (v_l + v_r) / 2,  ω = (v_r − v_l) / d_LR,

with v_l, v_r the track (sprocket) speeds. :class:`TrackModel` holds B and the yaw slip s (the fraction of the
rigid-body yaw rate (v_r − v_l) / B lost by skidding), so d_LR = B / (1 − s). In the simulator the crawler preset's
``wheel_base`` is the gauge B (what the tracks' encoders and a naive odometry assume) and the realism layer's yaw
slip (:data:`lidarnav.sim.realism.REALISM_PRESETS` ``"crawler"``: k_ω ~ N(1 − 0.15, 0.07) per episode) scales the
body's yaw rate, so the body turns at k_ω (v_r − v_l) / B = (v_r − v_l) / d_LR on average: the paper's eq. 6 with
d_LR = B / 0.85; its spread is the floor-to-floor variation of d_LR. Longitudinal track slip is the realism layer's
``slip_v_std`` (4 % for the crawler).

Mecanum base (paper 001's omnidirectional robot): four wheels with 45° rollers at (±l_x, ±l_y) in the X
arrangement; with r the wheel radius and k = l_x + l_y, the wheel speeds (front-left, front-right, rear-left,
rear-right) of a body twist (v_x, v_y, ω) are

    w_fl = (v_x − v_y − k ω) / r,   w_fr = (v_x + v_y + k ω) / r,
    w_rl = (v_x + v_y − k ω) / r,   w_rr = (v_x − v_y + k ω) / r

(:class:`MecanumModel`), and :class:`OmniDrive` applies the limits and integrates the constant-twist SE(2) motion.
With v_y = 0 the left and right wheel pairs turn like a differential drive's wheels with track 2k, which is the
``wheel_base`` of the ``mecanum`` preset: the simulator, which integrates the unicycle model, drives the preset as
a differential robot with the same wheel speeds.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace
from typing import Literal

import numpy as np

from lidarnav.errors import ConfigError, InvalidCommandError


@dataclass(frozen=True)
class Command:
    """A body velocity command: v (m/s, forward) and omega (rad/s, counter-clockwise)."""

    v: float
    omega: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.v) and math.isfinite(self.omega)):
            raise InvalidCommandError(f"command must be finite, got v={self.v!r}, omega={self.omega!r}")


@dataclass(frozen=True)
class RobotConfig:
    name: str = "generic"
    wheel_radius: float = 0.1
    wheel_base: float = 0.4  # L: distance between the wheels
    max_v: float = 1.0
    min_v: float = -0.5
    max_omega: float = 2.0
    max_acc: float = 1.5  # m/s²
    max_alpha: float = 3.0  # rad/s²
    max_wheel_speed: float | None = None  # rad/s; None = no wheel limit beyond max_v / max_omega
    footprint: Literal["circle", "rect"] = "circle"
    radius: float = 0.25
    length: float = 0.5
    width: float = 0.4
    height: float = 0.5
    lidar_mount: tuple[float, float, float] = (0.0, 0.0, 0.3)  # x, y, z of the default LiDAR on the base
    extra: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        for f in ("wheel_radius", "wheel_base", "max_v", "max_omega", "max_acc", "max_alpha", "height"):
            v = getattr(self, f)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"RobotConfig.{f} must be > 0, got {v!r}")
        if self.min_v > 0 or self.min_v > self.max_v:
            raise ConfigError(f"RobotConfig.min_v must be <= 0 and <= max_v, got {self.min_v}")
        if self.footprint not in ("circle", "rect"):
            raise ConfigError(f"RobotConfig.footprint must be 'circle' or 'rect', got {self.footprint!r}")
        if self.footprint == "circle" and not self.radius > 0:
            raise ConfigError("RobotConfig.radius must be > 0")
        if self.footprint == "rect" and not (self.length > 0 and self.width > 0):
            raise ConfigError("RobotConfig.length and width must be > 0")

    @property
    def bounding_radius(self) -> float:
        return self.radius if self.footprint == "circle" else 0.5 * math.hypot(self.length, self.width)

    @property
    def inscribed_radius(self) -> float:
        return self.radius if self.footprint == "circle" else 0.5 * min(self.length, self.width)

    def wheel_speeds(self, v: float, omega: float) -> tuple[float, float]:
        """(w_l, w_r) in rad/s for a body twist."""
        r, L = self.wheel_radius, self.wheel_base
        return ((v - 0.5 * L * omega) / r, (v + 0.5 * L * omega) / r)

    def twist_from_wheels(self, w_l: float, w_r: float) -> tuple[float, float]:
        r, L = self.wheel_radius, self.wheel_base
        return (0.5 * r * (w_r + w_l), r / L * (w_r - w_l))

    def to_dict(self) -> dict:
        return asdict(self)

    def with_(self, **kw) -> RobotConfig:
        return replace(self, **kw)


@dataclass(frozen=True)
class TrackModel:
    """Paper 004 eq. 6 for a tracked (crawler) base: ``gauge`` B (m, between the track centre lines),
    ``yaw_slip`` s in [0, 0.5) (fraction of the rigid yaw rate lost by skidding); d_LR = B / (1 − s)."""

    gauge: float
    yaw_slip: float = 0.15

    def __post_init__(self) -> None:
        if not (math.isfinite(self.gauge) and self.gauge > 0):
            raise ConfigError(f"TrackModel.gauge must be > 0, got {self.gauge!r}")
        if not (math.isfinite(self.yaw_slip) and 0 <= self.yaw_slip < 0.5):
            raise ConfigError(f"TrackModel.yaw_slip must be in [0, 0.5), got {self.yaw_slip!r}")

    @property
    def d_lr(self) -> float:
        """Virtual track spacing d_LR (m)."""
        return self.gauge / (1.0 - self.yaw_slip)

    def twist(self, v_l: float, v_r: float) -> tuple[float, float]:
        """Body (v, ω) from the track speeds (m/s): v = (v_l + v_r) / 2, ω = (v_r − v_l) / d_LR."""
        return (0.5 * (v_l + v_r), (v_r - v_l) / self.d_lr)

    def track_speeds(self, v: float, omega: float) -> tuple[float, float]:
        """(v_l, v_r) (m/s) that give the body twist (v, ω) on a floor with this slip."""
        h = 0.5 * self.d_lr * omega
        return (v - h, v + h)

    def turn_radius(self, v_l: float, v_r: float) -> float:
        """r_c of eq. 6, (v_l + v_r) d_LR / (2 (v_r − v_l)); ``inf`` for equal track speeds."""
        if v_r == v_l:
            return math.inf
        return (v_l + v_r) * self.d_lr / (2.0 * (v_r - v_l))


def track_model(config: RobotConfig) -> TrackModel:
    """The :class:`TrackModel` of a tracked preset (``extra["track_model"]``); ConfigError for wheeled robots."""
    tm = config.extra.get("track_model") if isinstance(config.extra, dict) else None
    if not isinstance(tm, dict):
        raise ConfigError(f"robot {config.name!r} has no track model (extra['track_model'])")
    return TrackModel(float(tm["gauge"]), float(tm["yaw_slip"]))


PRESETS: dict[str, RobotConfig] = {
    # Pioneer P3-DX (paper 000): 195 mm wheels, 381 mm track, ~0.45 m long x 0.38 m wide.
    "p3dx": RobotConfig(
        "p3dx",
        wheel_radius=0.0975,
        wheel_base=0.381,
        max_v=1.2,
        min_v=-0.3,
        max_omega=2.6,
        max_acc=1.0,
        max_alpha=2.5,
        footprint="circle",
        radius=0.26,
        length=0.455,
        width=0.381,
        height=0.5,
        lidar_mount=(0.0, 0.0, 0.6),
    ),
    # Clearpath Jackal (BARN): 0.508 x 0.430 m, 2.0 m/s; Hokuyo UST-10LX at (-0.065, 0, 0.01) above the base top.
    "jackal": RobotConfig(
        "jackal",
        wheel_radius=0.098,
        wheel_base=0.37559,
        max_v=2.0,
        min_v=-2.0,
        max_omega=4.0,
        max_acc=2.0,
        max_alpha=4.0,
        footprint="rect",
        radius=0.33,
        length=0.508,
        width=0.430,
        height=0.25,
        lidar_mount=(-0.065, 0.0, 0.2),
    ),
    # TurtleBot3 Burger-like: 33 mm wheels, 160 mm track, 0.22 m/s, 2.84 rad/s.
    "turtlebot3": RobotConfig(
        "turtlebot3",
        wheel_radius=0.033,
        wheel_base=0.160,
        max_v=0.22,
        min_v=-0.22,
        max_omega=2.84,
        max_acc=2.5,
        max_alpha=3.2,
        footprint="circle",
        radius=0.105,
        length=0.138,
        width=0.178,
        height=0.192,
        lidar_mount=(-0.032, 0.0, 0.172),
    ),
    # Paper 004's logistics inspection crawler (Fig. 11; its size is not given): a tracked base taken as
    # 0.70 x 0.50 m, 0.45 m high, track gauge B = 0.42 m, 80 mm sprockets; limits of its tests (§5: 1 m/s,
    # 1.5 rad/s); VLP-16 on top at 0.55 m. ``wheel_base`` is B; eq. 6's d_LR = B / (1 - 0.15) comes from the
    # realism layer's "crawler" yaw slip (module docstring). A D435i-like depth camera looks forward and down
    # from the front (``extra["depth_camera"]``, see lidarnav.sensors.depth.DepthCameraConfig.d435i).
    # Paper 001's omnidirectional robot (its size is not given): a mecanum base of 0.60 x 0.50 m, 76 mm wheels at
    # l_x = 0.25, l_y = 0.22 m; 1 m/s forward, 0.8 m/s sideways, 2 rad/s, wheels at most 14 rad/s (1.06 m/s at the
    # rim); VLP-16 at 0.6 m. ``wheel_base`` = 2 (l_x + l_y): the differential equivalent for v_y = 0 (docstring).
    "mecanum": RobotConfig(
        "mecanum",
        wheel_radius=0.076,
        wheel_base=0.94,
        max_v=1.0,
        min_v=-1.0,
        max_omega=2.0,
        max_acc=1.5,
        max_alpha=3.0,
        max_wheel_speed=14.0,
        footprint="rect",
        radius=0.39,
        length=0.60,
        width=0.50,
        height=0.45,
        lidar_mount=(0.0, 0.0, 0.6),
        extra={"drive": "mecanum", "mecanum": {"half_length": 0.25, "half_width": 0.22, "max_vy": 0.8}},
    ),
    "crawler": RobotConfig(
        "crawler",
        wheel_radius=0.08,
        wheel_base=0.42,
        max_v=1.0,
        min_v=-0.5,
        max_omega=1.5,
        max_acc=1.0,
        max_alpha=2.0,
        footprint="rect",
        radius=0.43,
        length=0.70,
        width=0.50,
        height=0.45,
        lidar_mount=(0.0, 0.0, 0.55),
        extra={
            "track_model": {"gauge": 0.42, "yaw_slip": 0.15},
            "depth_camera": {"x": 0.33, "y": 0.0, "z": 0.35, "pitch_deg": 20.0},
        },
    ),
}


def preset(name: str) -> RobotConfig:
    try:
        return PRESETS[name]
    except KeyError:
        raise ConfigError(f"unknown robot preset {name!r}; choose from {sorted(PRESETS)}") from None


def integrate_arc(x: float, y: float, th: float, v: float, w: float, dt: float) -> tuple[float, float, float]:
    """Exact unicycle motion for constant (v, ω) over dt."""
    if abs(w) < 1e-9:
        return (x + v * dt * math.cos(th), y + v * dt * math.sin(th), th)
    th2 = th + w * dt
    R = v / w
    return (
        x + R * (math.sin(th2) - math.sin(th)),
        y - R * (math.cos(th2) - math.cos(th)),
        (th2 + math.pi) % (2 * math.pi) - math.pi,
    )


@dataclass
class RobotState:
    """Ground truth of a robot at time t (world frame); a = forward acceleration, alpha = angular."""

    x: float = 0.0
    y: float = 0.0
    theta: float = 0.0
    v: float = 0.0
    omega: float = 0.0
    a: float = 0.0
    alpha: float = 0.0
    t: float = 0.0
    # what the wheels turn at (the body twist before slip); NaN = the same as (v, omega). Wheel odometry reads
    # these, so slip (sim/realism.py) is drift the robot cannot see in its wheels.
    wheel_v: float = math.nan
    wheel_omega: float = math.nan
    vy: float = 0.0  # lateral body velocity (m/s): omnidirectional bases only (OmniDrive); the unicycle keeps 0

    def wheel_twist(self) -> tuple[float, float]:
        if math.isnan(self.wheel_v):
            return (self.v, self.omega)
        return (self.wheel_v, self.wheel_omega)

    def pose(self) -> np.ndarray:
        return np.array([self.x, self.y, self.theta])


class DiffDrive:
    """Applies limits to commands and integrates the unicycle model."""

    def __init__(self, config: RobotConfig | str = "p3dx") -> None:
        self.config = preset(config) if isinstance(config, str) else config

    def limit(self, v_cmd: float, w_cmd: float, v: float, w: float, dt: float) -> tuple[float, float]:
        """The twist actually reached after dt: velocity, acceleration and wheel-speed limits applied."""
        if not (math.isfinite(v_cmd) and math.isfinite(w_cmd)):
            raise InvalidCommandError(f"command must be finite, got v={v_cmd!r}, omega={w_cmd!r}")
        c = self.config
        v_t = min(max(v_cmd, c.min_v), c.max_v)
        w_t = min(max(w_cmd, -c.max_omega), c.max_omega)
        dv = c.max_acc * dt
        dw = c.max_alpha * dt
        v_n = v + min(max(v_t - v, -dv), dv)
        w_n = w + min(max(w_t - w, -dw), dw)
        if c.max_wheel_speed is not None:
            wl, wr = c.wheel_speeds(v_n, w_n)
            m = max(abs(wl), abs(wr))
            if m > c.max_wheel_speed:
                k = c.max_wheel_speed / m
                v_n, w_n = v_n * k, w_n * k
        return v_n, w_n

    def step(self, state: RobotState, cmd: Command, dt: float) -> RobotState:
        if not dt > 0:
            raise ConfigError(f"dt must be > 0, got {dt}")
        v_n, w_n = self.limit(cmd.v, cmd.omega, state.v, state.omega, dt)
        x, y, th = integrate_arc(state.x, state.y, state.theta, v_n, w_n, dt)
        return RobotState(x, y, th, v_n, w_n, (v_n - state.v) / dt, (w_n - state.omega) / dt, state.t + dt)


# ---------------------------------------------------------------------------------------------------------
# omnidirectional (mecanum) base
# ---------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class OmniCommand:
    """A body velocity command of an omnidirectional base: vx (forward), vy (left) m/s, omega rad/s."""

    vx: float
    vy: float
    omega: float

    def __post_init__(self) -> None:
        if not all(math.isfinite(v) for v in (self.vx, self.vy, self.omega)):
            raise InvalidCommandError(
                f"command must be finite, got vx={self.vx!r}, vy={self.vy!r}, omega={self.omega!r}"
            )


@dataclass(frozen=True)
class MecanumModel:
    """Kinematics of four mecanum wheels in the X arrangement at (±half_length, ±half_width) (module docstring).
    Wheel order: front-left, front-right, rear-left, rear-right; rad/s."""

    wheel_radius: float
    half_length: float
    half_width: float

    def __post_init__(self) -> None:
        for f in ("wheel_radius", "half_length", "half_width"):
            v = getattr(self, f)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"MecanumModel.{f} must be > 0, got {v!r}")

    @property
    def k(self) -> float:
        return self.half_length + self.half_width

    def wheel_speeds(self, vx: float, vy: float, omega: float) -> np.ndarray:
        r, k = self.wheel_radius, self.k
        return np.array([vx - vy - k * omega, vx + vy + k * omega, vx + vy - k * omega, vx - vy + k * omega]) / r

    def twist(self, wheels) -> tuple[float, float, float]:
        """(vx, vy, omega) from the four wheel speeds (the least-squares inverse: exact for consistent wheels)."""
        fl, fr, rl, rr = (float(w) for w in np.asarray(wheels, dtype=float).ravel())
        r = self.wheel_radius
        return (r / 4 * (fl + fr + rl + rr), r / 4 * (-fl + fr + rl - rr), r / (4 * self.k) * (-fl + fr - rl + rr))


def mecanum_model(config: RobotConfig) -> MecanumModel:
    """The :class:`MecanumModel` of an omnidirectional preset (``extra["mecanum"]``); ConfigError otherwise."""
    m = config.extra.get("mecanum") if isinstance(config.extra, dict) else None
    if not isinstance(m, dict):
        raise ConfigError(f"robot {config.name!r} has no mecanum model (extra['mecanum'])")
    return MecanumModel(config.wheel_radius, float(m["half_length"]), float(m["half_width"]))


def integrate_twist(
    x: float, y: float, th: float, vx: float, vy: float, w: float, dt: float
) -> tuple[float, float, float]:
    """Exact planar motion for a constant body twist (vx, vy, ω) over dt (the SE(2) exponential)."""
    a = w * dt
    if abs(a) < 1e-9:
        dx, dy = vx * dt, vy * dt
    else:
        s, c = math.sin(a) / w, (1.0 - math.cos(a)) / w
        dx, dy = s * vx - c * vy, c * vx + s * vy
    ct, st = math.cos(th), math.sin(th)
    return (x + ct * dx - st * dy, y + st * dx + ct * dy, (th + a + math.pi) % (2 * math.pi) - math.pi)


class OmniDrive:
    """Limits and motion of an omnidirectional (mecanum) base: per-axis speed limits (``max_v`` / ``min_v`` forward,
    ``extra["mecanum"]["max_vy"]`` sideways, ``max_omega``), acceleration limits (``max_acc`` on the planar
    velocity vector, ``max_alpha``) and the wheel limit ``max_wheel_speed`` (the twist is scaled down as a whole
    so the fastest wheel turns at the limit, keeping the direction of travel)."""

    def __init__(self, config: RobotConfig | str = "mecanum") -> None:
        self.config = preset(config) if isinstance(config, str) else config
        self.model = mecanum_model(self.config)
        self.max_vy = float(self.config.extra["mecanum"].get("max_vy", self.config.max_v))

    def limit(self, cmd: OmniCommand, vx: float, vy: float, w: float, dt: float) -> tuple[float, float, float]:
        c = self.config
        tx = min(max(cmd.vx, c.min_v), c.max_v)
        ty = min(max(cmd.vy, -self.max_vy), self.max_vy)
        tw = min(max(cmd.omega, -c.max_omega), c.max_omega)
        dvx, dvy = tx - vx, ty - vy
        dv = math.hypot(dvx, dvy)
        if dv > c.max_acc * dt:
            s = c.max_acc * dt / dv
            dvx, dvy = dvx * s, dvy * s
        dw = min(max(tw - w, -c.max_alpha * dt), c.max_alpha * dt)
        nx, ny, nw = vx + dvx, vy + dvy, w + dw
        if c.max_wheel_speed is not None:
            m = float(np.abs(self.model.wheel_speeds(nx, ny, nw)).max())
            if m > c.max_wheel_speed:
                k = c.max_wheel_speed / m
                nx, ny, nw = nx * k, ny * k, nw * k
        return nx, ny, nw

    def step(self, state: RobotState, cmd: OmniCommand, dt: float) -> RobotState:
        if not dt > 0:
            raise ConfigError(f"dt must be > 0, got {dt}")
        if not isinstance(cmd, OmniCommand):
            raise InvalidCommandError(f"OmniDrive.step needs an OmniCommand, got {cmd!r}")
        vx, vy, w = self.limit(cmd, state.v, state.vy, state.omega, dt)
        x, y, th = integrate_twist(state.x, state.y, state.theta, vx, vy, w, dt)
        return RobotState(x, y, th, vx, w, (vx - state.v) / dt, (w - state.omega) / dt, state.t + dt, vy=vy)
