"""Omnidirectional (mecanum) base of paper 001: wheel kinematics, limits and the constant-twist motion."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lidarnav.errors import ConfigError, InvalidCommandError
from lidarnav.robot import (
    Command,
    DiffDrive,
    MecanumModel,
    OmniCommand,
    OmniDrive,
    RobotState,
    integrate_twist,
    mecanum_model,
    preset,
)

CFG = preset("mecanum")
MODEL = mecanum_model(CFG)


def test_wheel_speeds_and_twist_are_inverse():
    rng = np.random.default_rng(0)
    for vx, vy, w in rng.uniform(-1, 1, (50, 3)):
        assert np.allclose(MODEL.twist(MODEL.wheel_speeds(vx, vy, w)), (vx, vy, w), atol=1e-12)


def test_wheel_patterns():
    r = CFG.wheel_radius
    assert np.allclose(MODEL.wheel_speeds(0.5, 0, 0), 0.5 / r)  # forward: all wheels alike
    assert np.allclose(MODEL.wheel_speeds(0, 0.5, 0), np.array([-1, 1, 1, -1]) * 0.5 / r)  # strafe left
    spin = MODEL.wheel_speeds(0, 0, 1.0)
    assert np.allclose(spin, np.array([-1, 1, -1, 1]) * (0.25 + 0.22) / r)


def test_without_sideways_motion_it_is_the_differential_drive_of_the_preset():
    wl, wr = CFG.wheel_speeds(0.7, 0.9)
    fl, fr, rl, rr = MODEL.wheel_speeds(0.7, 0.0, 0.9)
    assert np.allclose([fl, rl], wl) and np.allclose([fr, rr], wr)
    assert CFG.wheel_base == pytest.approx(2 * MODEL.k)
    DiffDrive("mecanum")  # the simulator's drive accepts the preset


def test_constant_twist_motion_is_exact():
    x0 = (1.0, -2.0, 0.4)
    vx, vy, w, T = 0.6, -0.3, 0.8, 2.0
    exact = integrate_twist(*x0, vx, vy, w, T)
    x, y, th = x0
    n = 20000
    for _ in range(n):  # fine Euler steps in the world frame
        x += (math.cos(th) * vx - math.sin(th) * vy) * T / n
        y += (math.sin(th) * vx + math.cos(th) * vy) * T / n
        th += w * T / n
    assert np.allclose(exact[:2], (x, y), atol=1e-4) and math.isclose(exact[2], th, abs_tol=1e-9)


def test_drive_strafes_sideways_within_limits():
    d = OmniDrive("mecanum")
    st = RobotState(0.0, 0.0, math.pi / 2)
    for _ in range(100):
        st = d.step(st, OmniCommand(0.0, 2.0, 0.0), 0.05)
    assert st.vy == pytest.approx(0.8) and st.v == 0.0  # max_vy
    assert st.x < -3.0 and abs(st.y) < 1e-9 and st.theta == pytest.approx(math.pi / 2)  # facing +y, moved left
    # acceleration limit on the planar velocity: one step from rest
    s1 = d.step(RobotState(), OmniCommand(1.0, 0.8, 0.0), 0.1)
    assert math.hypot(s1.v, s1.vy) == pytest.approx(CFG.max_acc * 0.1)


def test_wheel_limit_scales_the_whole_twist():
    d = OmniDrive("mecanum")
    vx, vy, w = d.limit(OmniCommand(1.0, 0.8, 2.0), 1.0, 0.8, 2.0, 0.1)
    assert np.abs(MODEL.wheel_speeds(vx, vy, w)).max() == pytest.approx(CFG.max_wheel_speed)
    assert vy / vx == pytest.approx(0.8) and w / vx == pytest.approx(2.0)  # direction kept


def test_bad_input():
    with pytest.raises(InvalidCommandError, match="vy=nan"):
        OmniCommand(0.0, math.nan, 0.0)
    with pytest.raises(ConfigError, match="'p3dx' has no mecanum model"):
        OmniDrive("p3dx")
    with pytest.raises(ConfigError, match="half_width must be > 0"):
        MecanumModel(0.05, 0.2, 0.0)
    with pytest.raises(InvalidCommandError, match="needs an OmniCommand"):
        OmniDrive().step(RobotState(), (1.0, 0.0), 0.1)
    with pytest.raises(ConfigError, match="dt must be > 0"):
        OmniDrive().step(RobotState(), OmniCommand(0, 0, 0), 0.0)


def test_the_simulators_differential_drive_keeps_the_mecanum_wheel_limit():
    dd = DiffDrive("mecanum")
    st = RobotState()
    for _ in range(200):
        st = dd.step(st, Command(5.0, 5.0), 0.05)
    wl, wr = CFG.wheel_speeds(st.v, st.omega)
    assert max(abs(wl), abs(wr)) == pytest.approx(CFG.max_wheel_speed)


def test_wheel_pid_loop_drives_the_four_wheels_to_the_target_twist():
    from lidarnav.planning.pid import FirstOrderMotors
    from lidarnav.planning.pid_mecanum import MecanumWheelPID

    target = (0.4, -0.2, 0.4)  # fastest wheel 10.4 rad/s: the weak motors need 13 of the 14 allowed
    for loop, tol in ((True, 0.01), (False, None)):
        ctl = MecanumWheelPID("mecanum", kp=1.0, ki=4.0)
        motors = FirstOrderMotors(tau=0.15, gain=0.8)  # weak motors: 80 % of the command
        motors.reset(np.zeros(4))
        meas = np.zeros(4)
        for _ in range(300):
            cmd = ctl.update(target, meas, 0.01) if loop else ctl.target_wheels(target)
            meas = motors.step(cmd, 0.01)
        got = np.array(MODEL.twist(meas))
        if tol:
            assert np.allclose(got, target, atol=tol)  # the integral term makes up the weak motors
        else:
            assert np.allclose(got, 0.8 * np.array(target), atol=1e-3)  # feed-forward alone falls short
    fast = MecanumWheelPID().target_wheels((2.0, 1.0, 3.0))
    assert np.abs(fast).max() == pytest.approx(CFG.max_wheel_speed)
    with pytest.raises(ConfigError, match="four measured wheel speeds"):
        MecanumWheelPID().update(target, (0.0, 0.0), 0.01)
