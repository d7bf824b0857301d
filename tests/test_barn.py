"""The BARN benchmark: scoring rules, reference lengths, a short run_barn and the ``eval barn`` CLI."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest
from typer.testing import CliRunner

from lidarnav.data import data_path
from lidarnav.errors import ConfigError
from lidarnav.eval.barn import (
    RECORD_FIELDS,
    barn_config,
    barn_score,
    find_barn_worlds,
    parse_world_spec,
    run_barn,
    summarize,
    trial_seed,
)
from lidarnav.eval.cli_eval import eval_app, split_params
from lidarnav.world.importers import barn_reference_length, load_barn_path

BARN = data_path("barn")
needs_barn = pytest.mark.skipif(not (BARN / "worlds").is_dir(), reason="BARN data not found")
runner = CliRunner()


# -- rules ---------------------------------------------------------------------------------------------
def test_score_caps_at_two_and_eight_times_optimal():
    ref = 10.0  # optimal time 5 s at 2 m/s
    assert barn_score(True, 4.0, ref) == pytest.approx(0.5)  # faster than 2x optimal: capped at 0.5
    assert barn_score(True, 10.0, ref) == pytest.approx(0.5)
    assert barn_score(True, 20.0, ref) == pytest.approx(0.25)
    assert barn_score(True, 40.0, ref) == pytest.approx(0.125)
    assert barn_score(True, 90.0, ref) == pytest.approx(0.125)  # slower than 8x optimal: floor 1/8
    assert barn_score(False, 12.0, ref) == 0.0
    assert barn_score(False, math.nan, ref) == 0.0  # a failure needs no time
    with pytest.raises(ConfigError):
        barn_score(True, 5.0, 0.0)


def test_world_spec():
    assert parse_world_spec(None) is None and parse_world_spec("all") is None
    assert parse_world_spec("0-3,7, 9-9") == {0, 1, 2, 3, 7, 9}
    assert parse_world_spec([4, 2]) == {2, 4}
    for bad in ("3-1", "a", "1,,2"):
        with pytest.raises(ConfigError):
            parse_world_spec(bad)


def test_summary_fractions_and_seeds():
    recs = [
        {"world": 1, "success": True, "collision": False, "timeout": False, "score": 0.5, "time_s": 8.0},
        {"world": 1, "success": False, "collision": True, "timeout": False, "score": 0.0, "time_s": 3.0},
        {"world": 2, "success": False, "collision": False, "timeout": True, "score": 0.0, "time_s": 100.0},
        {"world": 3, "success": True, "collision": False, "timeout": False, "score": 0.3, "time_s": 10.0},
    ]
    s = summarize(recs)
    assert (s["worlds"], s["trials"]) == (3, 4)
    assert (s["success"], s["collision"], s["timeout"]) == (0.5, 0.25, 0.25)
    assert s["mean_score"] == pytest.approx(0.2) and s["mean_time_success_s"] == pytest.approx(9.0)
    assert trial_seed(0, 5, 1) == trial_seed(0, 5, 1) != trial_seed(0, 5, 0)


def test_config_refuses_unknown_settings():
    cfg = barn_config("dwa", replan_period=0.5, controller_params={"max_vel_x": 0.9})
    assert cfg.replan_period == 0.5 and cfg.controller_params["max_vel_x"] == 0.9
    assert cfg.xy_goal_tolerance == 1.0 and cfg.time_limit == 100.0
    assert cfg.lidar_fov == pytest.approx(math.radians(270))
    with pytest.raises(ConfigError):
        barn_config("dwa", no_such_setting=1)
    assert split_params(["replan_period=0.5", "controller.max_vel_x=1", "sim_time=1.0"]) == {
        "replan_period": 0.5,
        "controller_params": {"max_vel_x": 1, "sim_time": 1.0},
    }


@needs_barn
def test_reference_length_of_a_real_path():
    n, _, pf = find_barn_worlds(BARN)[0]
    cells = np.load(pf).astype(float)
    pts = np.column_stack([cells[:, 0] * 0.15 - 4.575, cells[:, 1] * 0.15 + 5.075])
    pts = np.vstack([[-2.25, 3.0], pts, [-2.25, 13.0]])
    expected = sum(math.dist(a, b) for a, b in zip(pts[:-1], pts[1:], strict=True))
    got = barn_reference_length(load_barn_path(pf))
    assert got == pytest.approx(expected, rel=1e-12)
    assert 10.0 <= got < 20.0  # at least the straight start -> goal distance


# -- running ------------------------------------------------------------------------------------------
@needs_barn
def test_run_barn_records_and_outputs(tmp_path):
    chosen = [n for n, _, _ in find_barn_worlds(BARN)][:2]
    out = tmp_path / "barn.json"
    res = run_barn(BARN, worlds=chosen, out=out)
    assert (res["worlds"], res["trials"]) == (2, 2)
    assert [r["world"] for r in res["records"]] == chosen
    for r in res["records"]:
        assert set(RECORD_FIELDS) <= set(r)
        assert r["success"] + r["collision"] + r["timeout"] == 1
        assert 0.0 <= r["score"] <= 0.5 and 0.0 < r["time_s"] <= 100.0 + 1e-6
        if r["success"]:
            assert r["goal_error_m"] <= 1.0
            assert r["score"] == pytest.approx(barn_score(True, r["time_s"], r["reference_length_m"]), abs=1e-5)
    for k in ("success", "collision", "timeout", "mean_score"):
        assert 0.0 <= res[k] <= 1.0
    assert res["success"] + res["collision"] + res["timeout"] == pytest.approx(1.0)
    saved = json.loads(out.read_text())
    assert saved["records"] == res["records"]
    # the easiest worlds (the first ones) are driven to the goal
    assert res["success"] == 1.0, res["records"]

    # the same trials in two processes give the same records; CSV output
    csv_out = tmp_path / "barn.csv"
    res2 = run_barn(BARN, worlds=chosen, workers=2, out=csv_out)

    def strip(recs):
        return [{k: v for k, v in r.items() if k != "wall_s"} for r in recs]

    assert strip(res2["records"]) == strip(res["records"])
    rows = list(csv.DictReader(csv_out.open()))
    assert [int(r["world"]) for r in rows] == chosen and set(rows[0]) == set(RECORD_FIELDS)


def test_run_barn_refuses_bad_input(tmp_path):
    with pytest.raises(ConfigError):
        run_barn(tmp_path)  # no worlds folder
    with pytest.raises(ConfigError):
        run_barn(BARN, trials=0)
    with pytest.raises(ConfigError):  # a bad controller parameter is refused before any trial runs
        run_barn(BARN, controller_params={"no_such_parameter": 1})


def test_plan_radius_sets_the_global_costmap_band():
    from lidarnav.navigation.navigator import Navigator, NavigatorConfig
    from lidarnav.robot import preset
    from lidarnav.world import Scene, Solid

    scene = Scene(bounds=(0.0, 0.0, 4.0, 4.0))
    scene.add(Solid.rect(1.9, 0.0, 2.1, 1.5))
    jackal = preset("jackal")
    true_map = NavigatorConfig(map="true")
    assert Navigator(scene, jackal, true_map).costmap.inscribed_radius == pytest.approx(jackal.inscribed_radius)
    cfg = barn_config("dwa", privileged_map=True)
    assert cfg.plan_radius == pytest.approx(jackal.bounding_radius)
    assert Navigator(scene, jackal, cfg).costmap.inscribed_radius == pytest.approx(jackal.bounding_radius)
    # the sensed map (the default) inflates its obstacles by the same band
    sensed = Navigator(scene, jackal, barn_config("dwa"))
    assert sensed.config.map == "sensed" and sensed.plan_inscribed_radius == pytest.approx(jackal.bounding_radius)
    with pytest.raises(ConfigError):
        NavigatorConfig(plan_radius=-0.1)


@needs_barn
def test_cli_prints_a_table_then_json():
    n = find_barn_worlds(BARN)[0][0]
    r = runner.invoke(eval_app, ["barn", str(BARN), "--worlds", str(n), "--trials", "1",
                                 "--param", "controller.max_vel_x=1.0"])
    assert r.exit_code == 0, r.output
    lines = r.output.strip().splitlines()
    assert any(line.startswith("success") for line in lines)
    summary = json.loads(lines[-1])
    for k in ("worlds", "trials", "success", "collision", "timeout", "mean_score"):
        assert k in summary
    assert summary["worlds"] == 1 and summary["trials"] == 1
    assert (summary["map"], summary["localization"], summary["realism"]) == ("sensed", "scan_matching", True)
    assert summary["success_ci"][0] <= summary["success"] <= summary["success_ci"][1]
    r = runner.invoke(eval_app, ["barn", str(BARN), "--worlds", str(n), "--trials", "1", "--privileged-map",
                                 "--ideal", "--json"])
    assert r.exit_code == 0, r.output
    old = json.loads(r.output.strip().splitlines()[-1])
    assert (old["map"], old["localization"], old["realism"]) == ("true", "ground_truth", False)

    r = runner.invoke(eval_app, ["barn", str(BARN), "--worlds", "100000"])
    assert r.exit_code == 2 and "no BARN worlds" in r.output


@needs_barn
def test_clock_starts_after_the_first_tenth_of_a_metre():
    """As the official run.py: the trial time counts from 0.1 m of motion, the simulated time from t = 0, and the
    score uses the former; the trial ends when the true pose enters the 1 m circle."""
    n, wf, pf = find_barn_worlds(BARN)[0]
    from lidarnav.eval.barn import run_barn_trial

    rec = run_barn_trial(n, wf, pf, "dwa", 0, 0)
    assert rec["success"]
    assert 0.0 < rec["sim_time_s"] - rec["time_s"] < 2.0  # latency + acceleration: the first 0.1 m takes a while
    assert rec["score"] == pytest.approx(barn_score(True, rec["time_s"], rec["reference_length_m"]), abs=1e-5)
    assert rec["goal_error_m"] <= 1.0 + 1e-9 and rec["goal_error_m"] > 0.9  # ended on entering the circle


def test_world_bootstrap_and_wilson_intervals():
    from lidarnav.eval.barn import wilson_interval, world_bootstrap

    lo, hi = wilson_interval(95, 100)
    assert lo < 0.95 < hi and hi < 1.0 and lo == pytest.approx(0.8882, abs=1e-3)
    recs = [{"world": w, "score": 0.5 if w % 2 else 0.0} for w in range(40) for _ in range(10)]
    lo, hi = world_bootstrap(recs, "score", seed=1)
    assert lo < 0.25 < hi and hi - lo > 0.1  # worlds, not the 400 trials, are the independent units
    same = [{"world": w, "score": 0.3} for w in range(5) for _ in range(3)]
    assert world_bootstrap(same, "score") == pytest.approx((0.3, 0.3))
