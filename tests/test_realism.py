"""The realism layer (sim/realism.py): command latency and jitter, motor lag within limits, slip that the wheel
odometry cannot see, delayed exteroceptive readings; seeded and off by default."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lidarnav.errors import ConfigError
from lidarnav.robot import Command, RobotConfig, preset
from lidarnav.sensors import WheelOdometry
from lidarnav.sensors.base import Mount
from lidarnav.sensors.lidar import Lidar2D
from lidarnav.sensors.proprio import WheelOdometryConfig
from lidarnav.sim.realism import REALISM_PRESETS, CommandChannel, RealismConfig, realism_for
from lidarnav.sim.simulator import Simulator
from lidarnav.world.scene import Scene, Solid

NO_SLIP = dict(slip_v_std=0.0, yaw_slip_mean=0.0, yaw_slip_std=0.0, slip_noise=0.0)


def open_scene() -> Scene:
    sc = Scene(bounds=(-50.0, -50.0, 50.0, 50.0), name="open")
    sc.add(Solid.circle(45.0, 45.0, 0.5))
    return sc


def robot() -> RobotConfig:
    return RobotConfig("r", max_v=2.0, min_v=-1.0, max_omega=3.0, max_acc=100.0, max_alpha=100.0)


def drive(sim: Simulator, cmd: Command, steps: int) -> list[float]:
    vs = []
    for _ in range(steps):
        vs.append(sim.step(cmd).state.v)
    return vs


def test_command_latency_delays_motion_by_the_latency():
    cfg = RealismConfig(command_latency=0.25, command_jitter=0.0, motor_tau=0.0, scan_delay=0.0, **NO_SLIP)
    sim = Simulator(open_scene(), robot(), dt=0.1, realism=cfg)
    sim.reset((0.0, 0.0, 0.0))
    vs = drive(sim, Command(1.0, 0.0), 4)
    # the command acts from t = 0.25: nothing in the first two steps, then 1 m/s; moved 0.15 m by t = 0.4
    assert vs[0] == 0.0 and vs[1] == 0.0
    assert vs[3] == pytest.approx(1.0)
    assert sim.state.x == pytest.approx(0.15, abs=1e-6)
    ideal = Simulator(open_scene(), robot(), dt=0.1)
    ideal.reset((0.0, 0.0, 0.0))
    drive(ideal, Command(1.0, 0.0), 4)
    assert ideal.state.x == pytest.approx(0.4, abs=1e-6)


def test_commands_never_overtake_each_other():
    ch = CommandChannel(RealismConfig(command_latency=0.05, command_jitter=0.2), np.random.default_rng(0))
    arrivals = [ch.send(0.1 * k, float(k), 0.0) for k in range(200)]
    assert np.all(np.diff(arrivals) >= 0)
    assert ch.active(1e9) == (199.0, 0.0)


@pytest.mark.parametrize("tau", [0.05, 0.2])
def test_motor_follows_a_first_order_lag(tau):
    cfg = RealismConfig(command_latency=0.0, command_jitter=0.0, motor_tau=tau, scan_delay=0.0, substep=0.001,
                        **NO_SLIP)
    sim = Simulator(open_scene(), robot(), dt=0.1, realism=cfg)
    sim.reset((0.0, 0.0, 0.0))
    v = drive(sim, Command(1.0, 0.0), 3)
    t = 0.1 * np.arange(1, 4)
    assert np.allclose(v, 1.0 - np.exp(-t / tau), atol=2e-3)


def test_acceleration_limit_still_holds_under_the_motor_model():
    r = preset("p3dx")
    sim = Simulator(open_scene(), r, dt=0.1, realism=RealismConfig(motor_tau=0.0, **NO_SLIP))
    sim.reset((0.0, 0.0, 0.0))
    v = drive(sim, Command(r.max_v, 0.0), 20)
    assert np.all(np.diff([0.0, *v]) <= r.max_acc * 0.1 + 1e-9)
    assert max(v) <= r.max_v + 1e-9


def test_yaw_slip_is_drift_the_wheel_odometry_cannot_see():
    r = preset("jackal")
    cfg = realism_for("jackal").with_(yaw_slip_std=0.0, slip_noise=0.0, slip_v_std=0.0, command_jitter=0.0)
    odom = WheelOdometry(WheelOdometryConfig(slip_std=0.0, robot=r, seed=1))
    sim = Simulator(open_scene(), r, {"odom": odom}, dt=0.1, realism=cfg)
    sim.reset((0.0, 0.0, 0.0))
    for _ in range(30):
        sim.step(Command(0.0, 1.0))
    # the body turned (1 - 0.10) of what the wheels turned; the odometry integrates the wheels
    assert sim.state.omega == pytest.approx(0.9 * sim.state.wheel_omega, rel=1e-9)
    true_turn = sim.trajectory[-1, 3]
    odom_turn = odom.pose[2]
    assert true_turn == pytest.approx(0.9 * odom_turn, rel=0.02)


def test_scan_is_delayed_by_the_scan_delay():
    sc = Scene(bounds=(-10.0, -10.0, 20.0, 10.0))
    sc.add(Solid.rect(10.0, -5.0, 10.5, 5.0))
    lidar = Lidar2D(n_beams=1, fov=0.001, max_range=20.0, mount=Mount(0, 0, 0.2, 0), seed=0)
    cfg = RealismConfig(command_latency=0.0, command_jitter=0.0, motor_tau=0.0, scan_delay=0.2, **NO_SLIP)
    sim = Simulator(sc, robot(), {"scan": lidar}, dt=0.1, realism=cfg)
    sim.reset((0.0, 0.0, 0.0))
    for _ in range(10):
        step = sim.step(Command(1.0, 0.0))
    scan = step.observation["scan"]
    # the robot is at x = 1.0 now; the scan was taken 0.2 s earlier at x = 0.8 and says so in its stamp
    assert sim.state.x == pytest.approx(1.0, abs=1e-6)
    assert float(scan.ranges[0]) == pytest.approx(10.0 - 0.8, abs=1e-4)
    assert sim.state.t - scan.t == pytest.approx(0.2, abs=1e-9)


def test_same_seed_same_motion_other_seed_other_slip():
    def run(seed):
        cfg = realism_for("jackal").with_(seed=seed)
        sim = Simulator(open_scene(), preset("jackal"), dt=0.1, realism=cfg)
        sim.reset((0.0, 0.0, 0.0))
        for k in range(40):
            sim.step(Command(1.0, 0.5 * math.sin(0.2 * k)))
        return sim.trajectory

    a, b, c = run(3), run(3), run(4)
    assert np.array_equal(a, b)
    assert not np.allclose(a[-1, 1:4], c[-1, 1:4])


def test_realism_collision_rests_at_contact():
    sc = Scene(bounds=(-2.0, -2.0, 10.0, 2.0))
    sc.add(Solid.rect(3.0, -2.0, 3.2, 2.0))
    r = RobotConfig("c", radius=0.25, max_v=2.0, max_acc=10.0)
    sim = Simulator(sc, r, dt=0.1, realism=RealismConfig())
    sim.reset((0.0, 0.0, 0.0))
    for _ in range(40):
        step = sim.step(Command(2.0, 0.0))
        if step.collided:
            break
    assert step.collided
    assert sim.state.x + 0.25 <= 3.0 + 1e-9
    assert sim.state.x + 0.25 >= 3.0 - 2e-3


@pytest.mark.parametrize("field,value", [("command_latency", -0.1), ("substep", 0.0), ("yaw_slip_mean", 0.7),
                                         ("motor_tau", math.nan), ("scan_delay", 2.0)])
def test_bad_realism_settings_are_config_errors(field, value):
    with pytest.raises(ConfigError):
        RealismConfig(**{field: value})


def test_presets_and_off_by_default():
    assert realism_for("jackal").yaw_slip_mean > 0 and realism_for("crawler").yaw_slip_mean > 0
    assert realism_for("p3dx") == REALISM_PRESETS["default"] and realism_for("p3dx").yaw_slip_mean == 0
    sim = Simulator(open_scene(), robot(), dt=0.1)
    assert sim.realism is None
