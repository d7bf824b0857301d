"""benchmarks/faults_report.py: the matrix table from finished cells, and the monitor's paired price (issue 23)."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

_SPEC = importlib.util.spec_from_file_location(
    "faults_report", Path(__file__).resolve().parent.parent / "benchmarks" / "faults_report.py")
fr = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(fr)


def _run(d: Path, safety: bool, outcomes: dict, seed: int = 5, shift: float = 0.0) -> Path:
    (d / "cells").mkdir(parents=True)
    for (ctl, fault), outs in outcomes.items():
        recs = [{"episode": i, "world_seed": 10**9 + i, "start": [0.0, 0.0, 0.0], "goal": [3.0 + shift, 1.0],
                 "outcome": o, "success": o == "success"} for i, o in enumerate(outs)]
        st = {"seed": seed, "episodes": len(outs), "kinds": "corridor",
              "config": {"safety": safety, "fault": fault, "max_leg": 8}}
        (d / "cells" / f"{ctl}__{fault}.json").write_text(json.dumps({"settings": st, "records": recs}))
    return d


def test_paired_price_and_matrix(tmp_path, capsys):
    on = _run(tmp_path / "on", True, {("classic-dwa", "none"): ["success"] * 8 + ["timeout", "timeout"],
                                      ("classic-dwa", "lidar_nan"): ["success"] * 9 + ["collision"]})
    off = _run(tmp_path / "off", False, {("classic-dwa", "none"): ["success"] * 9 + ["collision"]})
    out = fr.main([str(on), "--off", str(off)])
    (p,) = out["price"]
    # on: 8 of 10; off: 9 of 10 (episode 8 only off; episode 9 neither)
    assert (p["success_on"], p["success_off"], p["price_points"]) == (0.8, 0.9, 10.0)
    assert (p["only_on"], p["only_off"], p["collisions_on"], p["collisions_off"]) == (0, 1, 0, 1)
    assert out["collisions"] == 1 and out["controllers"][0]["collision_faults"] == ["lidar_nan"]
    assert "| classic-dwa | 10 | 0.80 | 0.90 | +10.0 | 0 / 1 |" in capsys.readouterr().out


def test_runs_of_other_episodes_are_refused(tmp_path):
    on = _run(tmp_path / "on", True, {("classic-dwa", "none"): ["success"] * 4})
    other_seed = _run(tmp_path / "off1", False, {("classic-dwa", "none"): ["success"] * 4}, seed=6)
    with pytest.raises(SystemExit, match="not the same episodes"):
        fr.main([str(on), "--off", str(other_seed)])
    moved = _run(tmp_path / "off2", False, {("classic-dwa", "none"): ["success"] * 4}, shift=1.0)
    with pytest.raises(SystemExit, match="different episodes"):
        fr.main([str(on), "--off", str(moved)])


def test_the_price_pooled_over_seeds(tmp_path, capsys):
    ctl = ("classic-dwa", "none")
    on5 = _run(tmp_path / "on5", True, {ctl: ["success"] * 8 + ["timeout", "timeout"]})
    off5 = _run(tmp_path / "off5", False, {ctl: ["success"] * 9 + ["collision"]})
    on6 = _run(tmp_path / "on6", True, {ctl: ["success"] * 20}, seed=6)
    off6 = _run(tmp_path / "off6", False, {ctl: ["success"] * 18 + ["collision", "collision"]}, seed=6)
    out = fr.main(["--pair", str(on5), str(off5), "--pair", str(on6), str(off6)])
    (p,) = out["pooled"]
    # 30 paired: on 8 + 20 = 28, off 9 + 18 = 27; only on 0 + 2, only off 1 + 0
    assert (p["episodes"], p["success_on"], p["success_off"]) == (30, round(28 / 30, 4), 0.9)
    assert (p["only_on"], p["only_off"], p["collisions_off"], p["seeds"]) == (2, 1, 3, [5, 6])
    assert p["price_points"] == round(100 * (27 - 28) / 30, 2)
    assert "| classic-dwa | 5, 6 | 30 |" in capsys.readouterr().out
    with pytest.raises(SystemExit, match="seed given twice"):
        fr.main(["--pair", str(on5), str(off5), "--pair", str(on5), str(off5)])
    with pytest.raises(SystemExit, match="with and one without"):
        fr.main(["--pair", str(off5), str(on5)])


def test_the_committed_records_read_as_the_run(tmp_path):
    """benchmarks/faults_judgement.sh save's gzipped cells give the same report as the run's folder."""
    import gzip
    import subprocess

    outcomes = {("classic-dwa", "none"): ["success"] * 3 + ["timeout"],
                ("il-cnn-scan", "lidar_nan"): ["success", "collision", "success", "success"]}
    run = _run(tmp_path / "out" / "on810", True, outcomes)
    script = Path(__file__).resolve().parent.parent / "benchmarks" / "faults_judgement.sh"
    res = tmp_path / "res"
    env = {"PATH": "/usr/bin:/bin", "OUT": str(tmp_path / "out"), "RES": str(res)}
    subprocess.run(["bash", str(script), "save"], check=True, env=env)
    saved = sorted(p.name for p in (res / "on810").iterdir())
    assert saved == ["classic-dwa__none.json.gz", "il-cnn-scan__lidar_nan.json.gz"]
    assert json.loads(gzip.decompress((res / "on810" / saved[0]).read_bytes()))["records"][3]["outcome"] == "timeout"
    a, b = fr.main([str(run)]), fr.main([str(res / "on810")])
    assert a == b and a["collisions"] == 1
    back = tmp_path / "back"
    subprocess.run(["bash", str(script), "restore"], check=True, env={**env, "OUT": str(back)})
    assert fr.main([str(back / "on810")]) == a


def test_two_versions_of_the_monitor_on_the_same_episodes(tmp_path, capsys):
    """--versus: every cell both runs hold, paired episode by episode (two monitor-on runs, as memory_frames)."""
    a = _run(tmp_path / "a", True, {("classic-dwa", "none"): ["success"] * 3 + ["timeout"],
                                    ("classic-dwa", "glass"): ["success", "collision", "success", "timeout"],
                                    ("il-cnn-scan", "none"): ["success"] * 4})
    b = _run(tmp_path / "b", True, {("classic-dwa", "none"): ["timeout"] + ["success"] * 3,
                                    ("classic-dwa", "glass"): ["success", "timeout", "success", "success"]})
    out = fr.main(["--versus", str(a), str(b)])
    rows = {r["fault"]: r for r in out["cells"]}
    assert sorted(rows) == ["glass", "none"]  # il-cnn-scan is in one run only
    g = rows["glass"]
    assert (g["success_a"], g["success_b"], g["b_minus_a_points"]) == (0.5, 0.75, 25.0)
    assert (g["only_a"], g["only_b"], g["collisions_a"], g["collisions_b"]) == (0, 1, 1, 0)
    assert (rows["none"]["only_a"], rows["none"]["only_b"], rows["none"]["b_minus_a_points"]) == (1, 1, 0.0)
    assert "| classic-dwa | `glass` | 4 | 0.50 | 0.75 | +25.0 | 0 / 1 |" in capsys.readouterr().out
    other = _run(tmp_path / "c", True, {("classic-dwa", "none"): ["success"] * 4}, seed=9)
    with pytest.raises(SystemExit, match="not the same episodes"):
        fr.main(["--versus", str(a), str(other)])
