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
