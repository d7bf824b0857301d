"""Robot kinematics: exact arc integration, wheel-speed relations, limits, presets and validation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lidarnav.errors import ConfigError, InvalidCommandError
from lidarnav.robot import PRESETS, Command, DiffDrive, RobotConfig, RobotState, integrate_arc, preset

finite = dict(allow_nan=False, allow_infinity=False)


def _angdiff(a, b):
    return (a - b + math.pi) % (2 * math.pi) - math.pi


def _numeric_arc(x, y, th, v, w, dt, n=2000):
    """Simpson integration of x' = v cos(th + w t), y' = v sin(th + w t) over [0, dt]."""
    t = np.linspace(0.0, dt, 2 * n + 1)
    wts = np.ones(2 * n + 1)
    wts[1:-1:2] = 4.0
    wts[2:-1:2] = 2.0
    h = dt / (2 * n)
    ang = th + w * t
    return x + v * h / 3 * np.sum(wts * np.cos(ang)), y + v * h / 3 * np.sum(wts * np.sin(ang)), th + w * dt


# ---------------------------------------------------------------------------------------------
# integrate_arc
# ---------------------------------------------------------------------------------------------
@settings(deadline=None, max_examples=80, derandomize=True)
@given(
    x=st.floats(-50, 50, **finite),
    y=st.floats(-50, 50, **finite),
    th=st.floats(-math.pi, math.pi, **finite),
    v=st.floats(-2, 2, **finite),
    w=st.floats(-4, 4, **finite).filter(lambda w: abs(w) > 1e-3),
    dt=st.floats(-2, 2, **finite),
)
def test_integrate_arc_is_a_circle(x, y, th, v, w, dt):
    x2, y2, th2 = integrate_arc(x, y, th, v, w, dt)
    R = v / w
    cx, cy = x - R * math.sin(th), y + R * math.cos(th)  # centre of the turning circle
    assert math.hypot(x2 - cx, y2 - cy) == pytest.approx(abs(R), abs=1e-9)
    assert _angdiff(th2, th + w * dt) == pytest.approx(0.0, abs=1e-9)
    assert -math.pi <= th2 < math.pi
    # the chord subtends the turned angle
    chord = math.hypot(x2 - x, y2 - y)
    assert chord == pytest.approx(2 * abs(R) * abs(math.sin(0.5 * w * dt)), abs=1e-9)
    # and the end point agrees with numerical integration of the unicycle ODE
    nx, ny, _ = _numeric_arc(x, y, th, v, w, dt)
    assert x2 == pytest.approx(nx, abs=1e-8) and y2 == pytest.approx(ny, abs=1e-8)


@settings(deadline=None, max_examples=50, derandomize=True)
@given(
    th=st.floats(-math.pi, math.pi, **finite),
    v=st.floats(-2, 2, **finite),
    dt=st.floats(0, 3, **finite),
)
def test_integrate_arc_straight_line_and_small_omega_limit(th, v, dt):
    x2, y2, th2 = integrate_arc(1.0, -2.0, th, v, 0.0, dt)
    assert x2 == pytest.approx(1.0 + v * dt * math.cos(th), abs=1e-12)
    assert y2 == pytest.approx(-2.0 + v * dt * math.sin(th), abs=1e-12)
    assert th2 == th
    # continuity: a tiny turn rate gives (almost) the same straight line
    for w in (1e-10, -1e-10, 1e-7, -1e-6):
        xa, ya, tha = integrate_arc(1.0, -2.0, th, v, w, dt)
        assert xa == pytest.approx(x2, abs=1e-4) and ya == pytest.approx(y2, abs=1e-4)
        assert _angdiff(tha, th) == pytest.approx(w * dt, abs=1e-9)


@settings(deadline=None, max_examples=50, derandomize=True)
@given(
    v=st.floats(-2, 2, **finite),
    w=st.floats(-4, 4, **finite),
    dt1=st.floats(0, 2, **finite),
    dt2=st.floats(0, 2, **finite),
)
def test_integrate_arc_composes_and_reverses(v, w, dt1, dt2):
    a = integrate_arc(0.5, 0.25, 0.3, v, w, dt1)
    b = integrate_arc(*a, v, w, dt2)
    c = integrate_arc(0.5, 0.25, 0.3, v, w, dt1 + dt2)
    assert b[0] == pytest.approx(c[0], abs=1e-9) and b[1] == pytest.approx(c[1], abs=1e-9)
    assert _angdiff(b[2], c[2]) == pytest.approx(0.0, abs=1e-9)
    back = integrate_arc(*c, v, w, -(dt1 + dt2))
    assert back[0] == pytest.approx(0.5, abs=1e-9) and back[1] == pytest.approx(0.25, abs=1e-9)
    assert _angdiff(back[2], 0.3) == pytest.approx(0.0, abs=1e-9)


def test_integrate_arc_quarter_circle_by_hand():
    # v = 1, w = 1 (R = 1) for pi/2 s from the origin heading +x: ends at (1, 1) heading +y
    x, y, th = integrate_arc(0.0, 0.0, 0.0, 1.0, 1.0, math.pi / 2)
    assert (x, y, th) == pytest.approx((1.0, 1.0, math.pi / 2), abs=1e-12)
    # turning right: ends at (1, -1) heading -y
    x, y, th = integrate_arc(0.0, 0.0, 0.0, 1.0, -1.0, math.pi / 2)
    assert (x, y, th) == pytest.approx((1.0, -1.0, -math.pi / 2), abs=1e-12)
    # turning in place
    x, y, th = integrate_arc(2.0, 3.0, 0.5, 0.0, 2.0, 0.25)
    assert (x, y, th) == pytest.approx((2.0, 3.0, 1.0), abs=1e-12)


# ---------------------------------------------------------------------------------------------
# wheel speeds
# ---------------------------------------------------------------------------------------------
@settings(deadline=None, max_examples=80, derandomize=True)
@given(
    name=st.sampled_from(sorted(PRESETS)),
    v=st.floats(-3, 3, **finite),
    w=st.floats(-5, 5, **finite),
)
def test_wheel_speed_relations_round_trip(name, v, w):
    cfg = PRESETS[name]
    r, L = cfg.wheel_radius, cfg.wheel_base
    wl, wr = cfg.wheel_speeds(v, w)
    # the documented relations v = r/2 (w_r + w_l), omega = r/L (w_r - w_l)
    assert 0.5 * r * (wr + wl) == pytest.approx(v, abs=1e-9)
    assert r / L * (wr - wl) == pytest.approx(w, abs=1e-9)
    v2, w2 = cfg.twist_from_wheels(wl, wr)
    assert v2 == pytest.approx(v, abs=1e-9) and w2 == pytest.approx(w, abs=1e-9)
    # the outer wheel turns faster when turning left
    if w > 1e-6:
        assert wr > wl


def test_wheel_speeds_by_hand():
    cfg = RobotConfig(wheel_radius=0.1, wheel_base=0.4)
    assert cfg.wheel_speeds(1.0, 0.0) == pytest.approx((10.0, 10.0))
    assert cfg.wheel_speeds(0.0, 1.0) == pytest.approx((-2.0, 2.0))  # wheels at ±0.2 m move ∓0.2 m/s
    assert cfg.twist_from_wheels(5.0, 15.0) == pytest.approx((1.0, 2.5))


# ---------------------------------------------------------------------------------------------
# limits
# ---------------------------------------------------------------------------------------------
def _drive(dd: DiffDrive, cmd: Command, seconds: float, dt: float = 0.05, state: RobotState | None = None):
    st_ = state or RobotState()
    out = [st_]
    for _ in range(int(round(seconds / dt))):
        st_ = dd.step(st_, cmd, dt)
        out.append(st_)
    return out


# presets whose speed limits are all reachable at once (the mecanum base's wheel limit is tested in test_omni.py)
UNCOUPLED = [n for n in sorted(PRESETS) if PRESETS[n].max_wheel_speed is None]


@pytest.mark.parametrize("name", UNCOUPLED)
def test_velocity_clamps(name):
    cfg = PRESETS[name]
    dd = DiffDrive(cfg)
    fwd = _drive(dd, Command(10 * cfg.max_v, 10 * cfg.max_omega), 10.0)[-1]
    assert fwd.v == pytest.approx(cfg.max_v) and fwd.omega == pytest.approx(cfg.max_omega)
    back = _drive(dd, Command(-10.0, -100.0), 10.0)[-1]
    assert back.v == pytest.approx(cfg.min_v) and back.omega == pytest.approx(-cfg.max_omega)
    # a command inside the limits is reached exactly
    ok = _drive(dd, Command(0.5 * cfg.max_v, -0.5 * cfg.max_omega), 10.0)[-1]
    assert ok.v == pytest.approx(0.5 * cfg.max_v) and ok.omega == pytest.approx(-0.5 * cfg.max_omega)


@pytest.mark.parametrize("name", UNCOUPLED)
def test_acceleration_limits_reached_over_time(name):
    cfg = PRESETS[name]
    dd = DiffDrive(cfg)
    dt = 0.01
    traj = _drive(dd, Command(cfg.max_v, cfg.max_omega), 5.0, dt)
    v = np.array([s.v for s in traj])
    w = np.array([s.omega for s in traj])
    t = np.array([s.t for s in traj])
    # ramps at exactly the limits until the targets are reached
    np.testing.assert_allclose(v, np.minimum(cfg.max_acc * t, cfg.max_v), atol=1e-9)
    np.testing.assert_allclose(w, np.minimum(cfg.max_alpha * t, cfg.max_omega), atol=1e-9)
    a = np.array([s.a for s in traj[1:]])
    assert a.max() == pytest.approx(cfg.max_acc) and a.min() == pytest.approx(0.0, abs=1e-9)
    # and braking is limited the same way
    stop = _drive(dd, Command(0.0, 0.0), 0.1, dt, traj[-1])
    assert stop[-1].v == pytest.approx(max(cfg.max_v - 0.1 * cfg.max_acc, 0.0))
    assert stop[1].v == pytest.approx(max(cfg.max_v - dt * cfg.max_acc, 0.0))


def test_limit_single_step():
    dd = DiffDrive(RobotConfig(max_acc=2.0, max_alpha=4.0))
    assert dd.limit(1.0, 1.0, 0.0, 0.0, 0.1) == pytest.approx((0.2, 0.4))
    assert dd.limit(-1.0, -1.0, 0.0, 0.0, 0.1) == pytest.approx((-0.2, -0.4))
    assert dd.limit(0.15, 0.3, 0.0, 0.0, 0.1) == pytest.approx((0.15, 0.3))


@pytest.mark.parametrize("v, w", [(1.0, 0.5), (0.8, -2.0), (0.1, 2.0), (-0.4, 1.5)])
def test_max_wheel_speed_scaling_keeps_curvature(v, w):
    cfg = RobotConfig(max_wheel_speed=6.0, max_acc=100.0, max_alpha=100.0)
    dd = DiffDrive(cfg)
    vn, wn = dd.limit(v, w, 0.0, 0.0, 1.0)
    wl, wr = cfg.wheel_speeds(v, w)
    if max(abs(wl), abs(wr)) > 6.0:
        assert max(abs(x) for x in cfg.wheel_speeds(vn, wn)) == pytest.approx(6.0)
        assert wn / vn == pytest.approx(w / v)  # same curvature: the path is unchanged, only slower
        assert abs(vn) < abs(v)
    else:
        assert (vn, wn) == pytest.approx((v, w))
    # without the wheel limit the command is reached unscaled
    assert DiffDrive(cfg.with_(max_wheel_speed=None)).limit(v, w, 0.0, 0.0, 1.0) == pytest.approx((v, w))


def test_step_integrates_the_limited_twist():
    dd = DiffDrive("p3dx")
    s0 = RobotState(1.0, 2.0, 0.3, 0.5, 0.2, t=4.0)
    s1 = dd.step(s0, Command(0.6, 0.1), 0.1)
    vn, wn = dd.limit(0.6, 0.1, 0.5, 0.2, 0.1)
    assert (s1.v, s1.omega) == (vn, wn)
    assert (s1.x, s1.y, s1.theta) == pytest.approx(integrate_arc(1.0, 2.0, 0.3, vn, wn, 0.1))
    assert s1.t == pytest.approx(4.1)
    assert s1.a == pytest.approx((vn - 0.5) / 0.1) and s1.alpha == pytest.approx((wn - 0.2) / 0.1)


# ---------------------------------------------------------------------------------------------
# presets and validation
# ---------------------------------------------------------------------------------------------
def test_presets_are_valid_and_distinct():
    assert set(PRESETS) == {"p3dx", "jackal", "turtlebot3", "crawler", "mecanum"}
    dicts = []
    for name, cfg in PRESETS.items():
        assert isinstance(cfg, RobotConfig) and cfg.name == name
        assert preset(name) is cfg
        assert cfg.min_v <= 0 < cfg.max_v and cfg.max_omega > 0
        assert cfg.bounding_radius >= cfg.inscribed_radius > 0
        RobotConfig(**cfg.to_dict())  # re-validates
        dicts.append(cfg.to_dict())
    for i in range(len(dicts)):
        for j in range(i + 1, len(dicts)):
            assert dicts[i] != dicts[j]
    assert PRESETS["jackal"].footprint == "rect"
    assert PRESETS["jackal"].bounding_radius == pytest.approx(0.5 * math.hypot(0.508, 0.430))
    assert PRESETS["jackal"].inscribed_radius == pytest.approx(0.215)
    assert PRESETS["p3dx"].footprint == "circle" and PRESETS["p3dx"].bounding_radius == 0.26
    assert PRESETS["turtlebot3"].max_v == 0.22
    assert DiffDrive("jackal").config is PRESETS["jackal"]
    with pytest.raises(ConfigError):
        preset("roomba")
    with pytest.raises(ConfigError):
        DiffDrive("roomba")


@pytest.mark.parametrize("v, w", [(math.nan, 0.0), (0.0, math.nan), (math.inf, 0.0), (0.0, -math.inf)])
def test_non_finite_command_raises(v, w):
    with pytest.raises(InvalidCommandError):
        Command(v, w)
    with pytest.raises(InvalidCommandError):
        DiffDrive("p3dx").limit(v, w, 0.0, 0.0, 0.1)


@pytest.mark.parametrize(
    "kw",
    [
        {"wheel_radius": 0.0},
        {"wheel_radius": -0.1},
        {"wheel_base": math.nan},
        {"max_v": 0.0},
        {"max_omega": -1.0},
        {"max_acc": math.inf},
        {"max_alpha": 0.0},
        {"height": 0.0},
        {"min_v": 0.1},
        {"min_v": -0.5, "max_v": 0.0},
        {"footprint": "triangle"},
        {"footprint": "circle", "radius": 0.0},
        {"footprint": "rect", "length": 0.0},
        {"footprint": "rect", "width": -0.2},
    ],
)
def test_bad_configs_raise(kw):
    with pytest.raises(ConfigError):
        RobotConfig(**kw)
