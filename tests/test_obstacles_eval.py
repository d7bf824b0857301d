"""Fig. 12's floor-level obstacles (eval/obstacles.py) and the scripted movers (sim/movers.py), issue 22."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lidarnav.errors import ConfigError
from lidarnav.robot import Command
from lidarnav.sim.movers import Mover, Movers
from lidarnav.world.scene import Scene, Solid


def corridor() -> Scene:
    sc = Scene(bounds=(-1.0, -3.0, 12.0, 3.0))
    sc.add(Solid.rect(-1.0, -3.0, 12.0, -2.8))
    sc.add(Solid.rect(-1.0, 2.8, 12.0, 3.0))
    return sc


def test_movers_walk_ping_pong_are_seen_and_yield_to_the_robot():
    from lidarnav.sensors import Lidar2D, Mount
    from lidarnav.sim.simulator import Simulator

    sc = corridor()
    tmpl = Solid.circle(6.0, -2.0, 0.25, 0.0, 1.75, "furniture", "person")
    sc.add(tmpl)
    m = Mover(len(sc.solids) - 1, tmpl, np.array([(6.0, -2.0), (6.0, 2.0)]), 1.0, radius=0.25)
    assert m.position(1.0) == (6.0, -1.0) and m.position(5.0) == (6.0, 1.0)  # 4 m out, then back
    lidar = Lidar2D(n_beams=360, max_range=10.0, mount=Mount(0, 0, 0.3, 0), seed=0)
    sim = Simulator(sc, "crawler", {"scan": lidar}, dt=0.1)
    Movers(sc, [m]).attach(sim)
    sim.reset((0.0, 0.0, 0.0))
    for _ in range(20):  # 2 s at 1 m/s: the person is at y = 0, 6 m ahead
        obs = sim.step(Command(0.0, 0.0)).observation
    assert math.isclose(sc.solids[-1].center[1], 0.0, abs_tol=1e-6)
    ahead = obs["scan"].ranges[np.argmin(np.abs(obs["scan"].angles))]
    assert abs(ahead - 5.75) < 0.05  # the scan sees it where it is now
    # a robot standing in its way: the person stops short of it instead of walking into it
    sim.reset((6.0, 1.0, 0.0))
    for _ in range(60):
        r = sim.step(Command(0.0, 0.0))
        assert not r.collided
    y = sc.solids[-1].center[1]
    assert y < 1.0 - 0.25 - sim.robot.bounding_radius - 0.35
    with pytest.raises(ConfigError):
        Mover(0, tmpl, np.array([(1.0, 1.0), (1.0, 1.0)]), 1.0)


@pytest.mark.parametrize("turn_back_after", [None, 2.0])
def test_a_held_mover_turns_back_after_its_wait_or_waits_for_ever(turn_back_after):
    from lidarnav.sim.simulator import Simulator

    sc = corridor()
    tmpl = Solid.circle(6.0, -2.0, 0.25, 0.0, 1.75, "furniture", "person")
    sc.add(tmpl)
    m = Mover(len(sc.solids) - 1, tmpl, np.array([(6.0, -2.0), (6.0, 2.5)]), 1.0, radius=0.25,
              turn_back_after=turn_back_after)  # fmt: skip
    sim = Simulator(sc, "crawler", {}, dt=0.1)
    Movers(sc, [m]).attach(sim)
    sim.reset((6.0, 1.0, 0.0))  # the robot stands in the person's way
    ys = []
    for _ in range(80):
        sim.step(Command(0.0, 0.0))
        ys.append(sc.solids[-1].center[1])
    stop = ys[30]  # it reached the robot's yield ring after ~2 s and stopped there
    assert max(ys) <= stop + 1e-9
    if turn_back_after is None:
        assert ys[-1] == pytest.approx(stop)  # both stand: the deadlock the turn-back rule removes
    else:
        assert min(ys[40:]) < stop - 1.0  # it walked back down the aisle after waiting
    sim.reset((6.0, 1.0, 0.0))
    assert m.direction == 1.0 and m.held == 0.0
    with pytest.raises(ConfigError, match="turn_back_after"):
        Mover(0, tmpl, np.array([(1.0, 1.0), (1.0, 3.0)]), 1.0, turn_back_after=0.0)


@pytest.mark.slow
def test_episodes_are_seeded_low_and_on_the_route():
    from lidarnav.eval.obstacles import LIDAR_HEIGHT, make_episode

    a = make_episode(1234, dynamic=True)
    b = make_episode(1234, dynamic=True)
    assert a[4] == b[4] and a[1] == b[1]
    sc, start, goal, movers, info = a
    low = [s for s in sc.solids if s.name.startswith("low")]
    assert len(info["low"]) >= 2 and len(low) >= len(info["low"])
    assert all(0.06 <= s.z_max <= 0.3 < LIDAR_HEIGHT for s in low)
    # each one is away from the start and the goal
    for s in low:
        x0, y0, x1, y1 = s.aabb()
        c = (0.5 * (x0 + x1), 0.5 * (y0 + y1))
        assert math.hypot(c[0] - start[0], c[1] - start[1]) > 1.0 and math.hypot(c[0] - goal[0], c[1] - goal[1]) > 1.0
    assert movers and all(sc.solids[m.index].name.startswith(m.kind) for m in movers)
    static = make_episode(1234, dynamic=False)[0]
    assert len(static.solids) == len(sc.solids) - len(movers)


@pytest.mark.slow
def test_a_2d_lidar_at_its_mounting_height_runs_into_a_floor_level_obstacle():
    from lidarnav.eval.obstacles import run_episode

    r2 = run_episode({"sensor": "2d", "world_seed": 900, "dynamic": False})
    assert r2["outcome"] == "collision" and r2["hit"].startswith("low"), r2
    with pytest.raises(ConfigError, match="sensor"):
        run_episode({"sensor": "4d", "world_seed": 900})


def test_the_global_path_keeps_off_gaps_the_dwa_circle_cannot_pass():
    """The crawler (0.5 m wide, inscribed 0.25 m) fits a 0.7 m gap, the DWA's checked circle (0.48 m) does not: the
    planner must take the open end of the wall, not the gap it would only spin in front of."""
    import dataclasses

    from lidarnav.eval.obstacles import navigator_config
    from lidarnav.navigation.navigator import Navigator
    from lidarnav.planning.base import Goal
    from lidarnav.robot import preset

    sc = Scene(bounds=(-1.0, -4.0, 12.0, 4.0))
    for rect in ((-1.0, -4.0, 12.0, -3.8), (-1.0, 3.8, 12.0, 4.0), (4.8, -3.8, 5.2, -0.35), (4.8, 0.35, 5.2, 2.3)):
        sc.add(Solid.rect(*rect))
    ys = {}
    for name, cfg in (("inscribed", dataclasses.replace(navigator_config("2d"), plan_radius=None)),
                      ("dwa circle", navigator_config("2d"))):  # fmt: skip
        nav = Navigator(sc, preset("crawler"), dataclasses.replace(cfg, map="true"), seed=0)
        r = nav.plan((1.0, 0.0), Goal(9.0, 0.0))
        assert r.success
        ys[name] = float(r.path[np.argmin(np.abs(r.path[:, 0] - 5.0)), 1])
        if name == "dwa circle":
            cc = nav.controller.config
            assert nav.plan_inscribed_radius == pytest.approx(cc.footprint_radius + cc.footprint_padding)
    assert abs(ys["inscribed"]) < 0.2  # what the old setting did: through the gap
    assert ys["dwa circle"] > 2.3  # around the wall's open end


@pytest.mark.parametrize(("p", "want"), [((5.0, 0.0), 0.0), ((5.0, 0.8), 0.3), ((10.4, 0.0), 0.5),
                                         ((10.2, 0.9), 0.5), ((-0.9, -0.5), 0.0)])  # fmt: skip
def test_lane_distance_is_to_the_swept_rectangle(p, want):
    from lidarnav.eval.obstacles import _lane_distance

    # a 1.8 x 1.0 m box driving from (0, 0) to (9, 0) sweeps x -0.9..9.9, y -0.5..0.5
    assert _lane_distance(p, (0.0, 0.0), (9.0, 0.0), 0.9, 0.5) == pytest.approx(want, abs=1e-9)
    # the same lane turned by 90 degrees
    assert _lane_distance((-p[1], p[0]), (0.0, 0.0), (0.0, 9.0), 0.9, 0.5) == pytest.approx(want, abs=1e-9)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [6007, 6060])
def test_forklift_lanes_keep_clear_of_the_goal(seed):
    """Development seeds whose forklift shuttled across (6007) or beside (6060) the goal without the rule: with it
    the lane keeps FORKLIFT_GOAL_CLEARANCE from the goal (or there is no forklift); the people are the same."""
    from lidarnav.eval.obstacles import FORKLIFT_GOAL_CLEARANCE, _lane_distance, make_episode

    def lanes_of(movers, goal):
        return [_lane_distance(goal, m.path[0], m.path[-1], 0.9, 0.5) for m in movers if m.kind == "forklift"]

    _, _, goal, old, _ = make_episode(seed, dynamic=True, lanes="anywhere")
    _, _, goal2, new, _ = make_episode(seed, dynamic=True)
    assert goal2 == goal
    assert min(lanes_of(old, goal)) < 0.3  # the case the rule is for
    assert all(d >= FORKLIFT_GOAL_CLEARANCE for d in lanes_of(new, goal))
    people = [(m.path.tolist(), m.speed, m.s) for m in old if m.kind == "person"]
    assert people == [(m.path.tolist(), m.speed, m.s) for m in new if m.kind == "person"]
    with pytest.raises(ConfigError, match="lanes"):
        make_episode(seed, dynamic=True, lanes="nowhere")
