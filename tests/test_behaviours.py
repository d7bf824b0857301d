"""Paper 001's behaviours, the decision hook, the oracle labeller and ``eval 3dmrm`` (issue 20)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from lidarnav.errors import ConfigError
from lidarnav.navigation.behaviours import (
    BEHAVIOURS,
    BehaviourConfig,
    BehaviourNavigator,
    _Capped,
    oracle_label,
)
from lidarnav.navigation.navigator import Navigator, NavigatorConfig
from lidarnav.planning.base import Goal
from lidarnav.robot import Command, preset
from lidarnav.world.scene import Scene, Solid

P3DX = preset("p3dx")


def _room():
    sc = Scene(bounds=(-1.0, -1.0, 9.0, 5.0))
    for x0, y0, x1, y1 in ((-1.0, -1.0, 9.0, -0.8), (-1.0, 4.8, 9.0, 5.0), (-1.0, -1.0, -0.8, 5.0),
                           (8.8, -1.0, 9.0, 5.0), (4.0, -1.0, 4.2, 3.0)):
        sc.add(Solid.rect(x0, y0, x1, y1, material="wall"))
    return sc


class _Fixed:
    def __init__(self, cmd):
        self.cmd = cmd

    def reset(self):
        pass

    def act(self, obs, goal):
        return self.cmd


@pytest.mark.parametrize("cmd,v_cap,w_cap,out", [
    (Command(0.5, 1.0), 0.25, math.inf, Command(0.25, 0.5)),
    (Command(0.5, 1.0), math.inf, 0.5, Command(0.25, 0.5)),
    (Command(0.2, 0.1), 0.25, 0.6, Command(0.2, 0.1)),
])
def test_speed_cap_keeps_the_arc(cmd, v_cap, w_cap, out):
    c = _Capped(_Fixed(cmd))
    c.v_cap, c.w_cap = v_cap, w_cap
    got = c.act(None, None)
    assert got.v == pytest.approx(out.v) and got.omega == pytest.approx(out.omega)


def test_normal_behaviour_drives_exactly_as_the_plain_navigator():
    sc = _room()
    cfg = NavigatorConfig(controller="dwa", time_limit=60.0)
    a = Navigator(sc, P3DX, cfg, 4).run((1.0, 1.0, 0.0), Goal(7.0, 1.0))
    nav = BehaviourNavigator(sc, P3DX, cfg, 4)
    b = nav.run((1.0, 1.0, 0.0), Goal(7.0, 1.0))
    assert a.success and b.success
    np.testing.assert_array_equal(a.trajectory, b.trajectory)
    assert {d[1] for d in nav.decisions} == {"normal"} and len(nav.decisions) >= a.time_s / 2.0 - 1


def test_avoid_caps_the_speed_and_search_explores_more():
    sc = _room()
    cfg = NavigatorConfig(controller="dwa", time_limit=150.0, progress_timeout=30.0)
    slow = BehaviourNavigator(sc, P3DX, cfg, 4, decider=lambda f: "avoid")
    r = slow.run((1.0, 1.0, 0.0), Goal(7.0, 1.0))
    assert r.success and np.max(np.abs(r.trajectory[:, 4])) <= 0.25 + 0.02
    seen = []
    search = BehaviourNavigator(sc, P3DX, cfg, 4, decider=lambda f: seen.append(f) or "search")
    r2 = search.run((1.0, 1.0, 0.0), Goal(7.0, 1.0))
    assert r2.success
    assert seen[0].behaviour == "normal" and seen[-1].behaviour == "search"
    assert not seen[0].goal_known and seen[-1].goal_known  # the goal behind the wall became known on the way
    assert r2.path_length_m > r.path_length_m  # it went to look first
    with pytest.raises(ConfigError, match="decider returned"):
        BehaviourNavigator(sc, P3DX, cfg, 4, decider=lambda f: "sprint").run((1.0, 1.0, 0.0), Goal(7.0, 1.0))


def test_sectors_are_counter_clockwise_from_the_heading():
    from lidarnav.navigation.behaviours import _sectors
    from lidarnav.planning.costmap import Costmap
    from lidarnav.world.grid import OccupancyGrid

    occ = np.zeros((100, 100), bool)
    unk = np.zeros((100, 100), bool)
    occ[:, 60:70] = True  # a block at x 6-7 m: to the right of a robot at (5, 5) facing +y
    unk[:, 0:40] = True  # unknown at x < 4 m: to its left
    cm = Costmap(OccupancyGrid(occ, 0.1, (0.0, 0.0)), inscribed_radius=0.0, inflation_radius=0.0, unknown=unk,
                 unknown_policy="free", unknown_cost=0)
    o, u = _sectors(cm, 5.0, 5.0, math.pi / 2, 3.0)
    assert min(o[4:]) > 0.05 and max(o[:4]) == 0.0  # sectors 4-7 (180-360 deg from the heading): the right
    assert min(u[:4]) > 0.05 and max(u[4:]) == 0.0
    o2, _ = _sectors(cm, 5.0, 5.0, -math.pi / 2, 3.0)  # turned round: the block is on its left
    assert min(o2[:4]) > 0.05 and max(o2[4:]) == 0.0


def test_features_describe_the_robots_own_view():
    sc = _room()
    nav = BehaviourNavigator(sc, P3DX, NavigatorConfig(controller="dwa", time_limit=5.0), 4)
    got = []
    nav.decider = lambda f: got.append(f) or "normal"
    nav.run((3.5, 1.0, math.pi / 2), Goal(1.0, 1.0))  # facing +y, the dividing wall 0.5 m to its right
    f = got[0]
    assert f.goal_bearing == pytest.approx(math.pi / 2, abs=0.1)  # the goal is to its left
    assert 0.3 < f.scan_min < 1.0  # the dividing wall
    vec = f.vector()
    assert vec.dtype == np.float32 and vec.shape == (8 + 16 + len(BEHAVIOURS),) and np.all(np.isfinite(vec))


def test_oracle_label_follows_true_clearance_then_the_map():
    sc = _room()
    nav = Navigator(sc, P3DX, NavigatorConfig(controller="dwa", time_limit=1.0), 0)
    nav.run((3.5, 1.0, math.pi / 2), Goal(1.0, 1.0))
    from lidarnav.navigation.behaviours import decision_features

    f = decision_features(nav, Goal(7.0, 1.0), BehaviourConfig())
    near = oracle_label(nav, f, BehaviourConfig(oracle_clearance=2.0))
    assert near == "avoid"
    far = oracle_label(nav, f, BehaviourConfig(oracle_clearance=0.01))
    assert far == ("search" if not f.goal_known and math.isfinite(f.frontier_distance) else "normal")


@pytest.mark.parametrize("kw", [{"decision_period": 0.0}, {"search_speed": 1.5}, {"avoid_speed": -1.0}])
def test_behaviour_config_checks(kw):
    with pytest.raises(ConfigError):
        BehaviourConfig(**kw)


def test_eval_3dmrm_cli_prints_the_interface_json():
    from typer.testing import CliRunner

    from lidarnav.cli import app

    res = CliRunner().invoke(app, ["eval", "3dmrm", "--decider", "normal", "--kinds", "office", "--episodes", "1",
                                   "--seed", "2", "--planar", "--json"])
    assert res.exit_code == 0, res.output
    s = json.loads(res.output.strip().splitlines()[-1])
    for k in ("episodes", "success", "collision", "decision_accuracy", "frontier_f1", "obstacle_f1", "coverage"):
        assert k in s
    assert s["episodes"] == 1 and 0.0 <= s["decision_accuracy"] <= 1.0 and 0.0 < s["coverage"] <= 1.0
    assert s["privileged"] is False
    # a planar robot's map is judged as such (with a 3D LiDAR the headline figures are the whole 3D map's)
    assert s["detection_map"] == ["planar map"] and s["obstacle_f1"] == s["planar_obstacle_f1"]


def test_supervised_baselines_train_on_traced_missions_and_decide(tmp_path):
    """eval 3dmrm --split train --trace collects (features, oracle label) per decision; each of dnn / rnn / lstm
    trains on them, reports held-out accuracy / RMSE / loss, and decides from a feature vector (the recurrent
    ones carrying their state through a mission)."""
    from lidarnav.errors import CheckpointError
    from lidarnav.eval.mrm import evaluate_mrm
    from lidarnav.learning.decision_sup import ARCHS, SupervisedDecider, load_missions, train_supervised
    from lidarnav.navigation.behaviours import DecisionFeatures

    _, train = evaluate_mrm("normal", ("office",), 1, seed=5, lidar3d=False, progress=False, split="train",
                            trace=True, explore_eps=0.5)
    r = train[0]
    assert r["world_seed"] < 10**9 and len(r["trace"]) == r["decisions"] >= 3
    assert any(t[2] != "normal" for t in r["trace"])  # the random share took other behaviours
    # each decision carries its time and the judge's goal distance, coverage and clearance; the end too
    ts = [t[3] for t in r["trace"]]
    assert all(len(t) == 7 for t in r["trace"]) and ts == sorted(ts) and len(r["trace_end"]) == 4
    assert r["trace_end"][1] == pytest.approx(r["goal_error_m"], abs=2e-3) and r["trace_end"][2] <= 1.0
    tp = tmp_path / "train.jsonl"
    tp.write_text(json.dumps(r) + "\n")
    from lidarnav.learning.rl.decision_offline import mission_transitions

    tr = mission_transitions([tp])  # the offline DQN's transitions from the same record
    assert len(tr["reward"]) == r["decisions"] and tr["terminated"][-1] == (r["outcome"] != "timeout")
    (x, y), = load_missions([tp])
    assert x.shape == (r["decisions"], 8 + 16 + 3) and set(y.tolist()) <= {0, 1, 2}
    f = DecisionFeatures(0.0, 5.0, 0.3, 0.2, 0.0, 1.5, (0.1,) * 8, (0.5,) * 8, False, 2.0, "normal")
    for arch in ARCHS:
        prov = train_supervised(arch, [tp], [tp], tmp_path / arch, epochs=2, seed=0)
        m = prov["val_metrics"]
        assert m["decisions"] == len(y) and 0.0 <= m["accuracy"] <= 1.0 and 0.0 <= m["rmse"] <= 1.0 and m["loss"] > 0
        d = SupervisedDecider(tmp_path / arch)
        assert d(f) in BEHAVIOURS
        assert (d._state is None) == (arch == "dnn")
        d.reset()
        assert d._state is None
    s, recs = evaluate_mrm("dnn", ("office",), 1, seed=2, lidar3d=False, progress=False, model=tmp_path / "dnn")
    assert s["episodes"] == 1 and recs[0]["decisions"] >= 1 and recs[0]["decision_accuracy"] is not None
    with pytest.raises(CheckpointError):
        evaluate_mrm("lstm", ("office",), 1, lidar3d=False, progress=False, model=tmp_path / "none")
    bad = tmp_path / "bad.jsonl"
    bad.write_text('{"trace": [[[1.0], "fly", "normal"]]}\n')
    with pytest.raises(ConfigError, match="malformed"):
        load_missions([bad])
