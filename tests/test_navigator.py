"""The Navigator end to end in the simulator, and the navigate CLI."""

from __future__ import annotations

import json
import math

import pytest
from typer.testing import CliRunner

from lidarnav.cli import app
from lidarnav.navigation.navigator import Navigator, NavigatorConfig
from lidarnav.planning.base import Goal
from lidarnav.world import Scene, Solid


def _room(with_wall: bool = False) -> Scene:
    s = Scene(bounds=(0.0, 0.0, 8.0, 6.0), ceiling_z=3.0)
    for x0, y0, x1, y1 in ((0, 0, 8, 0.1), (0, 5.9, 8, 6), (0, 0, 0.1, 6), (7.9, 0, 8, 6)):
        s.add(Solid.rect(x0, y0, x1, y1))
    if with_wall:  # a wall across the room: the right half is unreachable
        s.add(Solid.rect(4.0, 0.0, 4.2, 6.0))
    else:
        s.add(Solid.box(4.0, 3.0, 0.8, 0.8, 0.3, material="furniture"))
    return s


@pytest.mark.parametrize("controller", ["dwa", "pure-pursuit"])
def test_reaches_goal_around_an_obstacle(controller):
    nav = Navigator(_room(), "p3dx", NavigatorConfig(controller=controller, time_limit=60.0))
    res = nav.run((1.0, 3.0, 0.0), Goal(7.0, 3.0))
    assert res.success, res
    assert not res.collided and res.goal_error_m <= 0.25
    assert res.min_clearance_m > 0.0
    assert res.path_length_m >= 6.0 - 0.3  # at least the straight-line distance minus the tolerance


def test_unreachable_goal_is_a_clear_no_path():
    nav = Navigator(_room(with_wall=True), "p3dx")
    res = nav.run((1.0, 3.0, 0.0), Goal(6.5, 3.0))
    assert not res.success
    assert res.reason.startswith("no path")
    assert res.time_s == 0.0


def test_start_inside_the_inflation_zone_escapes():
    nav = Navigator(_room(), "p3dx", NavigatorConfig(time_limit=60.0))
    r = nav.robot.radius
    res = nav.run((0.1 + r + 0.03, 3.0, math.pi), Goal(2.5, 1.5))  # 3 cm from the wall, facing it
    assert res.success, res
    assert not res.collided


def test_navigate_cli_json(tmp_path):
    res = CliRunner().invoke(app, ["navigate", "--world", "cluttered", "--seed", "3", "-o", str(tmp_path / "m.png"),
                                   "--json"])
    assert res.exit_code == 0, res.output
    rec = json.loads(res.output.strip().splitlines()[-1])
    for key in ("success", "time_s", "path_length_m", "goal_error_m", "min_clearance_m"):
        assert key in rec
    assert (tmp_path / "m.png").read_bytes()[:4] == b"\x89PNG"


def test_stopped_goal_check():
    """With the stopped goal check the mission ends only with the robot at rest inside the tolerances;
    without it, as soon as the pose is inside them (never later)."""
    times = {}
    for check in (True, False):
        cfg = NavigatorConfig(time_limit=60.0, stopped_goal_check=check, xy_goal_tolerance=0.3)
        nav = Navigator(_room(), "p3dx", cfg)
        res = nav.run((1.0, 1.0, 0.0), Goal(6.5, 1.2, yaw=math.pi / 2))
        assert res.success, res
        assert res.goal_error_m <= 0.3 and res.yaw_error_rad <= cfg.yaw_goal_tolerance
        st = nav.sim.state
        if check:
            assert abs(st.v) <= cfg.trans_stopped_velocity and abs(st.omega) <= cfg.rot_stopped_velocity
        times[check] = res.time_s
    assert times[True] >= times[False]


def test_stopped_velocities_are_validated():
    with pytest.raises(Exception, match="stopped_velocity"):
        NavigatorConfig(trans_stopped_velocity=-1.0)


def test_barn_counts_a_moving_arrival():
    from lidarnav.eval.barn import barn_config

    assert barn_config().stopped_goal_check is False


def test_scan_matching_localisation_beats_drifting_odometry():
    """With strongly slipping wheels the PL-ICP-corrected estimate stays much closer to the truth than the
    raw odometry, and the matches mostly succeed."""
    drift = {}
    for loc in ("odometry", "scan_matching"):
        cfg = NavigatorConfig(localization=loc, odometry_slip=0.05, time_limit=40.0)
        nav = Navigator(_room(), "p3dx", cfg, seed=3)
        res = nav.run((1.0, 1.0, 0.0), Goal(6.5, 4.5))
        est, st = nav.pose_estimate(), nav.sim.state
        drift[loc] = math.hypot(est[0] - st.x, est[1] - st.y) + abs(est[2] - st.theta)
        if loc == "scan_matching":
            assert res.success, res
            assert nav.match_stats["matches"] > 50 and nav.match_stats["failed"] < 0.2 * nav.match_stats["matches"]
    assert drift["scan_matching"] < 0.05
    assert drift["scan_matching"] < 0.5 * drift["odometry"]


def test_bad_localization_is_a_config_error():
    with pytest.raises(Exception, match="localization"):
        NavigatorConfig(localization="gps")


def _cul_de_sac() -> Scene:
    """A 3 m corridor (y 0-3) whose far end (x = 16) is closed; the goal lies beyond it, reached through the hall
    above (y 3-10): seen from the start the corridor looks open (its end is 15 m off, past the 10 m LiDAR)."""
    s = Scene(bounds=(0.0, 0.0, 24.0, 10.0), ceiling_z=3.0)
    for x0, y0, x1, y1 in ((0, 0, 24, 0.1), (0, 9.9, 24, 10), (0, 0, 0.1, 10), (23.9, 0, 24, 10),
                           (3.0, 3.0, 16.0, 3.1), (15.9, 0.1, 16.0, 3.0)):  # fmt: skip
        s.add(Solid.rect(x0, y0, x1, y1))
    return s


def test_a_detour_found_on_the_way_is_driven_without_recoveries():
    # when the closed end comes into range the path to go jumps from ~14 m to ~25 m; measured against the best
    # distance of the first path, driving back and round would look like no progress for ~20 s and set off the
    # recoveries; the detour rule restarts the measure on the new path
    nav = Navigator(_cul_de_sac(), "p3dx", NavigatorConfig(time_limit=150.0, localization="ground_truth"))
    res = nav.run((1.0, 1.5, 0.0), Goal(20.0, 1.5))
    assert res.success, res
    assert res.recoveries == 0, res
    assert res.path_length_m > 24.0  # it drove the way round, not through the wall
