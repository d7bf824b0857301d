"""The fault registry (lidarnav.sim.faults), sensor scale / bias / repeating windows, the actuator fault in the
simulator, and the fault matrix runner (lidarnav.eval.faults)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from lidarnav.errors import ConfigError, SensorError
from lidarnav.robot import Command, RobotState, preset
from lidarnav.sensors import Lidar2D, Mount
from lidarnav.sensors.base import Faults
from lidarnav.sim.faults import FAULTS, ActuatorFault, Fault, fault, register_fault
from lidarnav.sim.simulator import Simulator
from lidarnav.world.scene import Scene, Solid

REQUIRED = ("none", "lidar_dropout_10", "lidar_dropout_50", "lidar_dropout_90", "lidar_nan", "lidar_frozen",
            "camera_off", "odom_slip", "cmd_latency_200ms", "lidar_blackout", "lidar_bias", "lidar_scale", "glass",
            "black_surfaces", "camera_frozen", "odom_scale", "imu_bias", "actuator_saturation", "weak_wheel")


def _box_world() -> Scene:
    sc = Scene(bounds=(-5.0, -5.0, 5.0, 5.0))
    sc.add(Solid.rect(2.0, -3.0, 2.2, 3.0, material="wall", name="front"))
    sc.add(Solid.rect(-3.0, 2.0, 3.0, 2.2, material="wall", name="left"))
    sc.add(Solid.circle(-2.0, -2.0, 0.3, material="pillar", name="p"))
    return sc


def test_registry_names_stable_and_lookup():
    for name in REQUIRED:
        assert name in FAULTS, name
    assert fault(None).name == "none"
    with pytest.raises(ConfigError, match="lidar_dropout_10"):
        fault("no_such_fault")
    with pytest.raises(ConfigError, match="registered already"):
        register_fault(Fault("none", "dup"))


@pytest.mark.parametrize("scale,bias", [(1.05, 0.0), (1.0, 0.1), (0.9, -0.05)])
def test_lidar_scale_and_bias(scale, bias):
    sc = _box_world()
    clean = Lidar2D(n_beams=90, max_range=10.0, noise_std=0.0, mount=Mount(0, 0, 0.3, 0), seed=1)
    bad = Lidar2D(n_beams=90, max_range=10.0, noise_std=0.0, mount=Mount(0, 0, 0.3, 0), seed=1,
                  faults=Faults(scale=scale, bias=bias))
    sim = Simulator(sc, "p3dx", {"a": clean, "b": bad})
    obs = sim.reset((0.0, 0.0, 0.0))
    a, b = obs["a"].ranges, obs["b"].ranges
    fin = np.isfinite(a)
    assert fin.sum() > 10
    np.testing.assert_allclose(b[fin], np.maximum(a[fin] * scale + bias, 0.0), rtol=1e-5, atol=1e-5)
    assert np.array_equal(np.isfinite(b), fin)


def test_bias_keeps_ranges_nonnegative():
    sc = _box_world()
    lid = Lidar2D(n_beams=90, max_range=10.0, mount=Mount(0, 0, 0.3, 0), faults=Faults(bias=-100.0))
    sim = Simulator(sc, "p3dx", {"a": lid})
    r = sim.reset((0.0, 0.0, 0.0))["a"].ranges
    assert np.all(r[np.isfinite(r)] == 0.0)


def test_repeating_window():
    f = Faults(blackout=True, t_start=2.0, t_end=3.0, period=5.0)
    on = [t for t in np.arange(0, 15, 0.5) if f.active(float(t))]
    assert on == [2.0, 2.5, 7.0, 7.5, 12.0, 12.5]
    with pytest.raises(SensorError):
        Faults(blackout=True, t_start=0.0, t_end=6.0, period=5.0)
    with pytest.raises(SensorError):
        Faults(scale=0.0)


def test_frozen_lidar_keeps_its_stamp():
    sc = _box_world()
    lid = Lidar2D(n_beams=90, max_range=10.0, mount=Mount(0, 0, 0.3, 0), faults=fault("lidar_frozen").lidar)
    sim = Simulator(sc, "p3dx", {"scan": lid})
    sim.reset((0.0, 0.0, 0.0))
    stamps = []
    for _ in range(40):
        stamps.append(sim.step(Command(0.2, 0.0)).observation["scan"].t)
    assert max(stamps) < 2.0 + 1e-9  # nothing newer than the freeze
    assert stamps[-1] == stamps[25]


def test_actuator_fault_weak_wheel_and_saturation():
    r = preset("p3dx")
    weak = ActuatorFault(right_gain=0.7)
    c = weak.apply(0.0, Command(0.5, 0.0), r.wheel_base)
    assert c.v == pytest.approx(0.5 * 0.85)
    assert c.omega < 0  # turns towards the weak (right) wheel
    sat = ActuatorFault(v_max=0.25, omega_max=0.5)
    c = sat.apply(0.0, Command(0.8, -2.0), r.wheel_base)
    assert (c.v, c.omega) == (0.25, -0.5)
    late = ActuatorFault(v_max=0.1, t_start=5.0)
    assert late.apply(1.0, Command(0.8, 0.0), r.wheel_base).v == 0.8


def test_simulator_weak_wheel_drifts_right():
    sc = Scene(bounds=(-10.0, -10.0, 10.0, 10.0))
    sim = Simulator(sc, "p3dx", {}, actuator=fault("weak_wheel").actuator)
    sim.reset((0.0, 0.0, 0.0))
    for _ in range(30):
        st = sim.step(Command(0.4, 0.0)).state
    assert st.theta < -0.3 and st.y < -0.1


def test_glass_world_same_geometry_seeded():
    sc = _box_world()
    g1 = fault("glass").world(sc, 3)
    g2 = fault("glass").world(sc, 3)
    assert [s.material for s in g1.solids] == [s.material for s in g2.solids]
    assert all(np.array_equal(a.aabb(), b.aabb()) for a, b in zip(sc.solids, g1.solids, strict=True))
    big = Scene(bounds=(-50.0, -50.0, 50.0, 50.0))
    big.extend(Solid.circle(float(i), 0.0, 0.2) for i in range(-40, 41))
    mats = [s.material for s in fault("black_surfaces").world(big, 1).solids]
    frac = mats.count("black") / len(mats)
    assert 0.25 < frac < 0.55
    assert fault("black_surfaces").world(big, 1).materials["black"].lidar_visibility < 0.5
    assert fault("none").world(sc, 1) is sc


def test_navigator_refuses_latency_fault_without_realism():
    from lidarnav.navigation.navigator import NavigatorConfig

    with pytest.raises(ConfigError, match="realism"):
        NavigatorConfig(fault="cmd_latency_200ms", realism=False)
    NavigatorConfig(fault="cmd_latency_200ms", realism=True)


def test_odom_scale_fault_makes_odometry_read_long():
    from lidarnav.navigation.navigator import Navigator, NavigatorConfig
    from lidarnav.planning.base import Goal

    sc = Scene(bounds=(-1.0, -3.0, 8.0, 3.0))
    nav = Navigator(sc, "p3dx", NavigatorConfig(fault="odom_scale", localization="odometry", time_limit=20.0,
                                                odometry_slip=0.0), seed=1)
    res = nav.run((0.0, 0.0, 0.0), Goal(4.0, 0.0))
    assert nav.odom.pose[0] > 0 and res.goal_error_m > 0.1  # it stops where the long-reading odometry says


def test_fault_matrix_runner_outputs_and_resume(tmp_path):
    from lidarnav.eval.faults import fault_controllers, run_matrix

    names = fault_controllers()
    assert "classic-dwa" in names and "il-cnn-scan" in names and "classic-pid-wheel" not in names
    cfg = {"min_leg": 3.0, "max_leg": 4.0}
    res = run_matrix("classic-dwa", "none,camera_off,weak_wheel", 1, 5, "corridor", False, 1, tmp_path, cfg)
    cells = {c["fault"]: c for c in res["cells"]}
    assert cells["camera_off"]["applies"] is False
    assert cells["none"]["episodes"] == 1 and cells["none"]["success"] in (0.0, 1.0)
    for f in ("faults.json", "faults.csv", "faults.png"):
        assert (tmp_path / f).stat().st_size > 0
    saved = json.loads((tmp_path / "faults.json").read_text())
    assert [c["fault"] for c in saved["cells"]] == ["none", "camera_off", "weak_wheel"]
    rec = json.loads((tmp_path / "cells" / "classic-dwa__weak_wheel.json").read_text())["records"]
    assert len(rec) == 1 and "collision_speed_mps" in rec[0]
    # a rerun takes the finished cells from disk: the same records, nothing re-run
    again = run_matrix("classic-dwa", "none,camera_off,weak_wheel", 1, 5, "corridor", False, 1, tmp_path, cfg)
    assert again["cells"] == res["cells"]
    assert again["wall_s"] < 0.5 * max(res["wall_s"], 1.0)
    # a run stopped after its first cell: that cell's episodes are in the sidecar (one runner run for the whole
    # matrix), and the rerun runs only the rest, to the same cells
    fresh = tmp_path / "stopped"

    class Stop(Exception):
        pass

    def stop(cell, wall):
        raise Stop(cell["fault"])

    with pytest.raises(Stop, match="none"):
        run_matrix("classic-dwa", "none,camera_off,weak_wheel", 1, 5, "corridor", False, 1, fresh, cfg, progress=stop)
    side = fresh / "cells" / "matrix.partial.jsonl"
    assert side.exists() and (fresh / "cells" / "classic-dwa__none.json").exists()
    assert not (fresh / "cells" / "classic-dwa__weak_wheel.json").exists()
    resumed = run_matrix("classic-dwa", "none,camera_off,weak_wheel", 1, 5, "corridor", False, 1, fresh, cfg)
    assert resumed["cells"] == res["cells"] and not side.exists()
    with pytest.raises(ConfigError, match="unknown faults"):
        run_matrix("classic-dwa", "bogus", 1, 5, "corridor")


def test_state_for_wheel_under_delivery_is_what_odometry_reads():
    # the weak wheel is an actuator fault: the encoders see the real (slower) wheel, so odometry follows the truth
    from lidarnav.sensors import WheelOdometry
    from lidarnav.sensors.proprio import WheelOdometryConfig

    sc = Scene(bounds=(-10.0, -10.0, 10.0, 10.0))
    odom = WheelOdometry(WheelOdometryConfig(slip_std=0.0, robot=preset("p3dx"), seed=0))
    sim = Simulator(sc, "p3dx", {"odom": odom}, actuator=fault("weak_wheel").actuator)
    sim.reset((0.0, 0.0, 0.0))
    for _ in range(20):
        obs = sim.step(Command(0.3, 0.0)).observation
    st: RobotState = sim.state
    assert math.hypot(obs["odom"].pose[0] - st.x, obs["odom"].pose[1] - st.y) < 0.02


def test_every_fault_controller_builds():
    """``--controller all`` takes every name of fault_controllers(): each must load (the shipped fusion networks
    are corridor followers without a goal and are not among them)."""
    import lidarnav.learning.fusion.controller  # noqa: F401  (registers fusion-* controllers, as the CLI does)
    from lidarnav.eval.faults import fault_controllers
    from lidarnav.eval.il_eval import ILEvalConfig, build_controller, resolve_controller
    from lidarnav.planning.base import make_controller
    from lidarnav.robot import preset

    names = fault_controllers()
    assert not any("fusion" in n for n in names)
    assert {"classic-dwa", "classic-pure-pursuit"} <= set(names)
    robot = ILEvalConfig().robot
    for name, (kind, model) in names.items():
        if kind == "classic":  # a local planner of the navigator
            assert make_controller(model, robot=preset(robot)) is not None, name
        else:
            assert build_controller(resolve_controller(kind, model), model, robot) is not None, name
