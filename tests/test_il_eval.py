"""``lidarnav eval il``: episode seeds, the learned-controller mission loop, outcomes, the classic navigator on the
same episodes, Wilson intervals, the paper-protocol tables and the CLI."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from lidarnav.errors import CheckpointError, ConfigError
from lidarnav.eval import il_eval
from lidarnav.eval.il_eval import (
    OUTCOMES,
    PAPER_ENVIRONMENTS,
    Episode,
    ILEvalConfig,
    evaluate,
    make_episodes,
    paper_episodes,
    run_episode,
    summarise,
    wilson_interval,
)
from lidarnav.eval.il_tables import paper_tables, start_frame
from lidarnav.learning.collect import is_training_seed
from lidarnav.learning.il_controller import ILController
from lidarnav.learning.models import build_model
from lidarnav.robot import Command, preset
from lidarnav.sim.simulator import Simulator

torch.set_num_threads(1)

REQUIRED_KEYS = {"episodes", "success", "collision", "timeout", "mean_goal_error_m"}


class Constant:
    """A controller that always sends one command and remembers what it was shown."""

    def __init__(self, v: float, w: float) -> None:
        self.cmd = Command(v, w)
        self.seen: list = []

    def reset(self) -> None:
        self.seen = []

    def act(self, observation, goal):
        self.seen.append((observation, goal))
        return self.cmd


@pytest.fixture(scope="module")
def corridor_episode() -> Episode:
    return make_episodes(["corridor"], 1, 0)[0]


# ---------------------------------------------------------------------------------------------------------
# episodes
# ---------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("seed", [0, 7, 999])
def test_episode_world_seeds_never_training_seeds(seed):
    eps = make_episodes(["corridor", "office", "hall"], 6, seed)
    assert [e.kind for e in eps] == ["corridor", "office", "hall"] * 2
    seeds = [e.world_seed for e in eps]
    assert len(set(seeds)) == len(seeds)
    assert not any(is_training_seed(s) for s in seeds)
    cfg = ILEvalConfig()
    r = preset(cfg.robot)
    for e in eps:
        assert cfg.min_leg <= e.distance <= cfg.max_leg
        sim = Simulator(e.scene(), r, {}, dt=0.1)
        assert sim.collides(*e.start) < 0 and sim.collides(e.goal[0], e.goal[1], 0.0) < 0
        assert e.goal[2] == pytest.approx(math.atan2(e.goal[1] - e.start[1], e.goal[0] - e.start[0]))


def test_episodes_deterministic_and_seed_dependent():
    a, b = make_episodes(["hall"], 2, 3), make_episodes(["hall"], 2, 3)
    assert a == b
    c = make_episodes(["hall"], 2, 4)
    assert [e.world_seed for e in a] != [e.world_seed for e in c]


@pytest.mark.parametrize("kinds, n", [([], 2), (["nope"], 2), (["hall"], 0)])
def test_bad_episode_requests(kinds, n):
    with pytest.raises(ConfigError):
        make_episodes(kinds, n, 0)


def test_paper_episodes_layout():
    eps = paper_episodes(0)
    assert len(eps) == 20
    assert [e.name for e in eps[::5]] == list(PAPER_ENVIRONMENTS)
    for name in PAPER_ENVIRONMENTS:
        mine = [e for e in eps if e.name == name]
        assert len({e.start for e in mine}) == 1  # one start pose, five goals
        g = np.array([e.goal[:2] for e in mine])
        assert np.min(np.hypot(*(g[:, None] - g[None]).transpose(2, 0, 1))[np.triu_indices(5, 1)]) >= 1.5
        assert not is_training_seed(mine[0].world_seed)
    ue4 = [e for e in eps if e.name == "UE4"][0]
    assert ue4.kind == "hall" and ue4.params["glass_facade"] and ue4.params["pillar_shape"] == "box"
    assert any(s.material == "glass" for s in ue4.scene().solids)


# ---------------------------------------------------------------------------------------------------------
# the mission loop
# ---------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "v, w, outcome",
    [(0.5, 0.0, "collision"), (0.0, 0.0, "stopped"), (0.0, 1.0, "timeout")],
)
def test_outcomes_of_simple_controllers(corridor_episode, v, w, outcome):
    cfg = ILEvalConfig(time_base=60.0, time_per_m=0.0, stall_time=1.0)
    if outcome == "timeout":
        cfg = ILEvalConfig(time_base=2.0, time_per_m=0.0)
    ctl = Constant(v, w)
    rec = run_episode(corridor_episode, ctl, cfg)
    assert rec["outcome"] == outcome and rec["success"] is False
    if outcome == "collision":
        assert rec["path_length_m"] > 0.5
    if outcome == "stopped":
        assert rec["time_s"] == pytest.approx(1.0 + 0.1, abs=0.11)
        assert rec["goal_error_m"] == pytest.approx(corridor_episode.distance, abs=1e-3)
    if outcome == "timeout":
        assert rec["time_s"] == pytest.approx(2.0, abs=0.11)
    s = summarise([rec])
    assert s[outcome] == 1.0 and sum(s[o] for o in OUTCOMES) == pytest.approx(1.0)


def test_observation_carries_raw_sweep_and_goal_bearing(corridor_episode):
    ctl = Constant(0.0, 1.0)
    run_episode(corridor_episode, ctl, ILEvalConfig(time_base=0.5, time_per_m=0.0))
    assert len(ctl.seen) == 5
    obs, goal = ctl.seen[0]
    xyz = obs.extra["cloud"].xyz
    assert xyz.ndim == 2 and xyz.shape[1] == 3 and len(xyz) > 5000  # a whole VLP-16 sweep, not 1080 points
    assert obs.pose == pytest.approx(corridor_episode.start)
    assert goal.yaw == pytest.approx(corridor_episode.goal[2]) and goal.xy_tolerance == ILEvalConfig().goal_radius
    # LiDAR frame: the sensor sits 0.6 m above the floor on the P3-DX, so the floor returns lie near z = -0.6
    assert np.min(xyz[:, 2]) == pytest.approx(-preset("p3dx").lidar_mount[2], abs=0.1)


@pytest.mark.parametrize("localization", ["ground_truth", "odometry"])
def test_untrained_model_runs_in_the_loop(corridor_episode, localization):
    torch.manual_seed(0)
    ctl = ILController(model_object=build_model("navcnn", "compact"), kind="navcnn")
    cfg = ILEvalConfig(localization=localization, time_base=1.0, time_per_m=0.0)
    rec = run_episode(corridor_episode, ctl, cfg)
    assert rec["outcome"] in OUTCOMES and rec["time_s"] <= 1.0 + 1e-6
    assert "stopped" not in ctl.last_info  # the network was actually run on the sweep
    assert rec["control_ms_mean"] > 0


def test_classic_navigator_succeeds_on_an_easy_episode(corridor_episode):
    rec = run_episode(corridor_episode, None, ILEvalConfig())
    assert rec["outcome"] == "success", rec
    assert rec["goal_error_m"] <= 0.4 and rec["path_length_m"] >= corridor_episode.distance - 0.5


def test_bad_model_path_is_a_clear_error(tmp_path, corridor_episode):
    missing = tmp_path / "missing.pt"
    with pytest.raises(CheckpointError, match="missing.pt"):
        evaluate([corridor_episode], "il-cnn", str(missing))
    res = CliRunner().invoke(_app(), ["eval", "il", "--model", str(missing), "--episodes", "1"])
    assert res.exit_code == 2 and "missing.pt" in res.output


# ---------------------------------------------------------------------------------------------------------
# statistics and tables
# ---------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("k, n, lo, hi", [(0, 10, 0.0, 0.2775), (5, 10, 0.2366, 0.7634), (20, 20, 0.8389, 1.0)])
def test_wilson_known_values(k, n, lo, hi):
    a, b = wilson_interval(k, n)
    assert a == pytest.approx(lo, abs=1e-3) and b == pytest.approx(hi, abs=1e-3)


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 500), st.data())
def test_wilson_contains_the_rate(n, data):
    k = data.draw(st.integers(0, n))
    lo, hi = wilson_interval(k, n)
    assert 0.0 <= lo <= k / n <= hi <= 1.0
    lo2, hi2 = wilson_interval(4 * k, 4 * n)
    assert hi2 - lo2 < hi - lo  # more episodes, a narrower interval


def _rec(i, kind, outcome, err, name=""):
    return {"episode": i, "name": name, "kind": kind, "world_seed": 10**9 + i, "start": [0.0, 0.0, math.pi / 2],
            "goal": [0.0, 5.0, math.pi / 2], "distance_m": 5.0, "outcome": outcome, "success": outcome == "success",
            "reason": outcome, "goal_error_m": err, "path_length_m": 6.0, "time_s": 20.0, "wall_s": 1.0,
            "final": [0.1, 4.9, 1.5]}


def test_summary_keys_rates_and_per_kind():
    recs = [_rec(0, "corridor", "success", 0.2), _rec(1, "hall", "collision", 3.0),
            _rec(2, "corridor", "timeout", 2.0), _rec(3, "hall", "success", 0.3)]
    s = summarise(recs, controller="x")
    assert REQUIRED_KEYS <= set(s) and {"path_length_m", "per_kind", "world_seeds", "success_ci95"} <= set(s)
    assert s["episodes"] == 4 and s["success"] == 0.5 and s["collision"] == 0.25 and s["timeout"] == 0.25
    assert s["mean_goal_error_m"] == pytest.approx(5.5 / 4) and s["mean_goal_error_success_m"] == pytest.approx(0.25)
    assert s["per_kind"]["hall"]["success"] == 0.5 and s["per_kind"]["corridor"]["timeout"] == 0.5
    assert s["world_seeds"] == [10**9 + i for i in range(4)]


def test_paper_tables_layout():
    recs = []
    for name in PAPER_ENVIRONMENTS:
        for j in range(5):
            recs.append(_rec(len(recs), "hall", "success" if j != 1 else "collision", 0.1, name))
    text = paper_tables(recs, "il-cnn")
    for k in range(2, 7):
        assert f"TABLE {k}." in text
    assert text.count("Average Success Rate") == 5 and text.count("80%") == 5
    assert "Failed (collision)" in text and "X" in text
    # start at the origin facing +y: the goal (0, 5) is 5 m straight ahead in the start frame
    assert "(5.0,0.0)" in text
    assert start_frame((1.0, 2.0, math.pi / 2), (1.0, 7.0)) == pytest.approx((5.0, 0.0))


# ---------------------------------------------------------------------------------------------------------
# CLI
# ---------------------------------------------------------------------------------------------------------
def _app():
    from lidarnav.cli import app

    return app


def test_cli_classic_json_last_line():
    res = CliRunner().invoke(_app(), ["eval", "il", "--controller", "classic", "--kinds", "corridor",
                                      "--episodes", "1", "--seed", "0", "--json"])
    assert res.exit_code == 0, res.output
    s = json.loads(res.output.strip().splitlines()[-1])
    assert REQUIRED_KEYS <= set(s) and s["episodes"] == 1 and s["success"] == 1.0
    assert not any(is_training_seed(w) for w in s["world_seeds"])


def test_cli_trained_model_auto_controller_and_set(tmp_path):
    from lidarnav.learning.train_il import train

    base = {"dataset": "synthetic", "synthetic": {"episodes": 4, "steps": 8}, "epochs": 1, "batch_size": 8,
            "progress": False, "torchscript": False, "threads": 1}
    train({**base, "model": {"kind": "pfeiffer", "size": "compact"}, "checkpoint_dir": str(tmp_path / "pf")},
          log=lambda *a: None)
    weights = tmp_path / "pf" / "best.pt"
    assert il_eval.resolve_controller("auto", str(weights)) == "il-pfeiffer"
    out = tmp_path / "eval.json"
    res = CliRunner().invoke(_app(), ["eval", "il", "--model", str(weights), "--kinds", "hall", "--episodes", "1",
                                      "--set", "time_base=1.0", "--set", "time_per_m=0", "--out", str(out), "--json"])
    assert res.exit_code == 0, res.output
    s = json.loads(res.output.strip().splitlines()[-1])
    assert s["controller"] == "il-pfeiffer" and s["episodes"] == 1 and REQUIRED_KEYS <= set(s)
    saved = json.loads(out.read_text())
    assert saved["records"][0]["time_s"] <= 1.0 + 1e-6 and saved["config"]["time_base"] == 1.0
    res = CliRunner().invoke(_app(), ["eval", "il", "--model", str(weights), "--set", "nope=1", "--episodes", "1"])
    assert res.exit_code == 2 and "nope" in res.output


def test_parallel_workers_give_the_same_records():
    eps = make_episodes(["hall"], 2, 5)
    drop = ("wall_s", "control_ms_mean")  # timings
    one = [{k: v for k, v in r.items() if k not in drop} for r in evaluate(eps, "classic")]
    two = [{k: v for k, v in r.items() if k not in drop} for r in evaluate(eps, "classic", workers=2)]
    assert one == two and [r["episode"] for r in two] == [0, 1]


@pytest.mark.parametrize(
    "controller, name, least",
    [("il-cnn", "il-cnn-compact", 5), ("il-cnn", "il-cnn-memory", 5), ("il-cnn", "il-cnn-scan", 5),
     ("il-pfeiffer", "il-pfeiffer-compact", 5)],
)
def test_shipped_model_drives_held_out_episodes(controller, name, least):
    """A committed model in the loop on six held-out worlds (seeds >= 10^9): a regression check of weights,
    preprocessing (memory, scan points) and controller together. Six of the ten episodes of seed 3 (0, 1, 4, 5,
    7, 8: the cheaper ones), on which every shipped model succeeded (session 21: of all ten, il-cnn-compact 9,
    il-cnn-memory 8, il-cnn-scan 9, il-pfeiffer-compact 8); one failure is allowed."""
    from lidarnav.learning.il_controller import SHIPPED_MODELS, WEIGHTS_DIR

    if not (WEIGHTS_DIR / SHIPPED_MODELS[name]).is_file():
        pytest.skip(f"{name} is not installed")
    eps = [make_episodes(["corridor", "hall"], 10, 3)[i] for i in (0, 1, 4, 5, 7, 8)]
    assert not any(is_training_seed(e.world_seed) for e in eps)
    recs = evaluate(eps, controller, name)
    assert sum(r["success"] for r in recs) >= least
    assert all(r["goal_error_m"] <= 0.4 for r in recs if r["success"])
