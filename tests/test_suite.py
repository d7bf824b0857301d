"""``lidarnav bench suite`` (issue 24): the suite file's validation, the cells, results.parquet queried with polars
and DuckDB, resume, and report.html opened in headless Chromium."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import pytest

from lidarnav.errors import ConfigError
from lidarnav.eval.suite import expand_tasks, load_suite, parse_suite

ROOT = Path(__file__).resolve().parents[1]
BASE = {"worlds": {"kinds": ["cluttered"], "seeds": [11]}, "controllers": ["dwa"]}


def _bad(patch: dict, match: str, drop: str | None = None) -> None:
    data = json.loads(json.dumps(BASE))
    for k, v in patch.items():
        if k.startswith("worlds."):
            data["worlds"][k.split(".", 1)[1]] = v
        else:
            data[k] = v
    if drop:
        data.pop(drop)
    with pytest.raises(ConfigError, match=match):
        parse_suite(data, "s.yaml")


def test_suite_file_errors_name_the_key():
    _bad({"episodes": 3}, r"s\.yaml: unknown key\(s\) episodes")
    _bad({"faults": ["none", "lidar_dropout_55"]}, r"faults: unknown fault\(s\) lidar_dropout_55")
    _bad({"controllers": ["dwa", "teb"]}, r"controllers: unknown controller 'teb'")
    _bad({"worlds.kinds": ["office", "moon"]}, r"worlds\.kinds: unknown world kind\(s\) moon")
    _bad({"worlds.size": 3}, r"worlds: unknown key\(s\) size")
    _bad({"worlds.seeds": [1, 1]}, r"worlds\.seeds: repeated 1")
    _bad({"worlds.seeds": ["a"]}, r"worlds\.seeds\[0\]: expected an integer")
    _bad({"episodes_per_cell": 0}, r"episodes_per_cell: expected an integer >= 1")
    _bad({"config": {"localisation": "odometry"}}, r"config: unknown or suite-set field\(s\) localisation")
    _bad({"config": {"fault": "none"}}, r"config: unknown or suite-set field\(s\) fault")
    _bad({"config": {"realism": False}, "faults": ["cmd_latency_50ms"]}, r"config \(with fault cmd_latency_50ms\)")
    _bad({"learning_curves": ["nowhere/history.json"]}, r"learning_curves\[0\]: no such file")
    _bad({}, r"controllers: missing", drop="controllers")


def test_example_suite_expands_to_32_paired_episodes():
    suite = load_suite(ROOT / "configs" / "suites" / "faults_small.yaml")
    assert [c.classic_controller for c in suite.controllers] == ["dwa", "pure-pursuit"]
    tasks, skipped = expand_tasks(suite)
    assert len(tasks) == 32 and not skipped
    assert len({t["cell"] for t in tasks}) == 16
    # every controller and fault drives the same start/goal pairs of a world
    by_world: dict = {}
    for t in tasks:
        by_world.setdefault((t["kind"], t["world_seed"], t["episode"]), set()).add((*t["start"], *t["goal"]))
    assert len(by_world) == 8 and all(len(v) == 1 for v in by_world.values())
    assert {t["config"]["classic_controller"] for t in tasks} == {"dwa", "pure-pursuit"}
    assert {t["config"]["fault"] for t in tasks} == {"none", "lidar_dropout_50"}


def test_camera_faults_are_not_run():
    suite = parse_suite({**BASE, "faults": ["none", "camera_off"]})
    tasks, skipped = expand_tasks(suite)
    assert skipped == [{"controller": "dwa", "fault": "camera_off"}]
    assert {t["fault"] for t in tasks} == {"none"}


@pytest.fixture(scope="module")
def suite_run(tmp_path_factory):
    """One tiny suite through the command line: 1 world, dwa, one episode (+ a not-applicable fault), with a
    training history for the learning curves."""
    from typer.testing import CliRunner

    from lidarnav.cli import app

    d = tmp_path_factory.mktemp("suite")
    hist = [{"epoch": e, "train_mae": 0.5 / e, "val_mae": 0.6 / e + 0.02, "train_seconds": 3.0} for e in range(1, 6)]
    (d / "history.json").write_text(json.dumps(hist))
    (d / "tiny.yaml").write_text(
        "name: tiny\nworlds: {kinds: [cluttered], seeds: [11]}\ncontrollers: [dwa]\n"
        "faults: [none, camera_off]\nepisodes_per_cell: 1\nlearning_curves: [history.json]\n"
    )
    out = d / "out"
    res = CliRunner().invoke(app, ["bench", "suite", str(d / "tiny.yaml"), "--out", str(out), "--json"])
    assert res.exit_code == 0, res.output
    return out, json.loads(res.stdout.strip().splitlines()[-1]), d


def test_suite_outputs_and_json(suite_run):
    out, js, _ = suite_run
    assert js["rows"] == 1 and js["cells"] == 1 and js["ran"] == 1
    assert js["not_applicable"] == [{"controller": "dwa", "fault": "camera_off"}]
    cell = js["per_cell"][0]
    assert cell["cell"] == "cluttered/11/dwa/none" and cell["episodes"] == 1
    lo, hi = cell["success_ci95"]
    assert 0 <= lo <= cell["success"] <= hi <= 1
    for k in ("results", "report", "summary_file", "records"):
        assert Path(js[k]).is_file(), k
    assert Path(js["results"]) == out / "results.parquet" and Path(js["report"]) == out / "report.html"


def test_parquet_queried_with_polars_and_duckdb(suite_run):
    import polars as pl

    out, js, _ = suite_run
    df = pl.read_parquet(out / "results.parquet")
    assert df.height == 1
    row = df.row(0, named=True)
    assert (row["kind"], row["world_seed"], row["controller"], row["fault"]) == ("cluttered", 11, "dwa", "none")
    assert row["success"] == (row["outcome"] == "success") and row["success"] == (js["per_cell"][0]["success"] == 1)
    assert len(row["trajectory_x"]) == len(row["trajectory_y"]) > 2
    assert abs(row["trajectory_x"][-1] - row["final_x"]) < 1e-3
    duckdb = pytest.importorskip("duckdb")
    got = duckdb.sql(
        f"SELECT controller, fault, count(*) AS n, avg(success::INT) AS s, avg(goal_error_m) AS e "
        f"FROM '{out / 'results.parquet'}' GROUP BY ALL"
    ).fetchall()
    assert got == [("dwa", "none", 1, float(row["success"]), pytest.approx(row["goal_error_m"]))]


def test_rerun_resumes_every_episode(suite_run):
    from typer.testing import CliRunner

    from lidarnav.cli import app

    out, first, d = suite_run
    res = CliRunner().invoke(app, ["bench", "suite", str(d / "tiny.yaml"), "--out", str(out), "--json"])
    assert res.exit_code == 0, res.output
    again = json.loads(res.stdout.strip().splitlines()[-1])
    assert again["ran"] == 0 and again["resumed"] == 1
    assert again["per_cell"] == first["per_cell"]


def test_report_has_tables_bars_trajectories_and_curves(suite_run):
    out, _, _ = suite_run
    page = (out / "report.html").read_text()
    assert page.startswith("<!DOCTYPE html>")
    for text in ("Controller × fault", "Success and collision", "Example trajectories", "Learning curves",
                 "Cells (world × controller × fault)", "cluttered/11/dwa/none/0", "camera_off"):
        assert text in page, text
    assert page.count("data:image/png;base64,") == 3  # bars, one controller's trajectory, one learning curve
    assert "http://" not in page and "https://" not in page  # self-contained


CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.mark.skipif(CHROMIUM is None, reason="Debian chromium is not installed (make sysdeps: apt install chromium)")
def test_report_renders_in_headless_chromium(suite_run, tmp_path):
    import numpy as np
    from PIL import Image

    out, _, _ = suite_run
    shot = tmp_path / "report.png"
    cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
           "--disable-background-networking", "--disable-component-update", "--disable-sync",
           f"--user-data-dir={tmp_path / 'profile'}", f"--screenshot={shot}", "--window-size=1200,900",
           (out / "report.html").resolve().as_uri()]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert shot.is_file(), proc.stderr[-2000:]
    img = np.asarray(Image.open(shot).convert("RGB"), dtype=float)
    assert img.shape == (900, 1200, 3)
    assert img.std() > 10  # not a blank page: text, tables and charts
    dark = (img.sum(axis=2) < 200).mean()  # some dark text pixels, not all dark
    assert 0.002 < dark < 0.5


def test_cli_refuses_a_bad_suite_file(tmp_path):
    from typer.testing import CliRunner

    from lidarnav.cli import app

    f = tmp_path / "bad.yaml"
    f.write_text("worlds: {kinds: [office], seeds: [1]}\ncontrollers: [dwa]\nfaults: [lidar_melted]\n")
    res = CliRunner().invoke(app, ["bench", "suite", str(f), "--out", str(tmp_path / "out"), "--json"])
    assert res.exit_code == 2
    assert "faults: unknown fault(s) lidar_melted" in res.output
    assert not (tmp_path / "out").exists()  # nothing was run or written


def test_given_world_files_are_worlds_of_the_suite(tmp_path):
    """worlds.files (issue 24: a suite of maps no generator made): paired episodes in each file, evaluation
    world seeds, the records carry the file, relative paths resolve beside the suite file."""
    from lidarnav.eval.suite import run_suite_task, summarise_cells
    from lidarnav.world.generators import generate
    from lidarnav.world.importers import save_ros_map
    from lidarnav.world.io import save_scene

    maps = tmp_path / "maps"
    maps.mkdir()
    save_scene(generate("office", 4242), maps / "office.yaml")
    save_ros_map(generate("corridor", 4343), maps / "corridor_map.yaml")
    (tmp_path / "s.yaml").write_text(
        "worlds: {files: [maps]}\ncontrollers: [dwa, il-cnn-scan]\nepisodes_per_cell: 2\n"
        "config: {max_leg: 5.0, time_base: 2.0, time_per_m: 0.0}\n"
    )
    suite = load_suite(tmp_path / "s.yaml")
    assert [Path(f).name for f in suite.files] == ["corridor_map.yaml", "office.yaml"] and not suite.kinds
    tasks, _ = expand_tasks(suite)
    assert len(tasks) == 2 * 2 * 2
    assert all(t["world_seed"] >= 10**9 and Path(t["world_file"]).parent == maps for t in tasks)
    pairs: dict = {}
    for t in tasks:
        pairs.setdefault((t["kind"], t["episode"]), set()).add((*t["start"], *t["goal"]))
    assert len(pairs) == 4 and all(len(v) == 1 for v in pairs.values())  # both controllers, the same episodes
    rec = run_suite_task(tasks[0])
    rec["task"] = tasks[0]["key"]
    assert rec["kind"] == "corridor_map.yaml" and rec["outcome"] in ("success", "collision", "timeout", "stopped")
    per_cell = summarise_cells([rec], suite)["per_cell"]
    assert [c["kind"] for c in per_cell] == ["corridor_map.yaml"]
    from lidarnav.eval.suite_report import _example_figures

    (cap, png), = _example_figures(suite, [rec])  # drawn on the file's own scene
    assert "corridor_map.yaml" in cap and png[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(ConfigError, match=r"worlds\.files: --worlds: .*nowhere\.yaml does not exist"):
        parse_suite({"worlds": {"files": ["nowhere.yaml"]}, "controllers": ["dwa"]}, "s.yaml", tmp_path)
    with pytest.raises(ConfigError, match="kinds and seeds go together"):
        parse_suite({"worlds": {"files": ["maps"], "kinds": ["office"]}, "controllers": ["dwa"]}, "s.yaml", tmp_path)
    with pytest.raises(ConfigError, match=r"worlds\.kinds: missing \(required unless worlds\.files"):
        parse_suite({"worlds": {}, "controllers": ["dwa"]}, "s.yaml")
