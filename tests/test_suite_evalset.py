"""A suite on ``lidarnav eval il``'s episode set (``worlds: {kinds, eval_seed, episodes}``, issue 24): the paper-000
tables as suite files — the same episodes and drives as ``eval il``, grouped per kind."""

from __future__ import annotations

import pytest

from lidarnav.errors import ConfigError
from lidarnav.eval.il_eval import ILEvalConfig, evaluate, make_episodes
from lidarnav.eval.suite import expand_tasks, parse_suite, run_suite

SET = {"worlds": {"kinds": ["corridor", "office"], "eval_seed": 3, "episodes": 2}, "controllers": ["dwa"]}
SAME = ("outcome", "reason", "time_s", "path_length_m", "goal_error_m", "final", "start", "goal", "world_seed", "kind",
        "estimate_error_m")


@pytest.mark.parametrize("worlds, top, match", [
    ({"kinds": ["office"], "eval_seed": 3, "episodes": 2, "seeds": [1]}, {},
     r"worlds: eval_seed and episodes .* seeds"),
    ({"kinds": ["office"], "eval_seed": 3}, {}, r"worlds: eval_seed and episodes go with kinds"),
    ({"kinds": ["office"], "eval_seed": 3, "episodes": 2}, {"episodes_per_cell": 2}, r"without episodes_per_cell"),
    ({"kinds": ["office"], "eval_seed": -3, "episodes": 2}, {}, r"worlds\.eval_seed: expected an integer >= 0"),
])
def test_eval_set_errors_name_the_key(worlds, top, match):
    with pytest.raises(ConfigError, match=match):
        parse_suite({"worlds": worlds, "controllers": ["dwa"], **top}, "s.yaml")


def test_the_tasks_are_eval_il_episodes():
    suite = parse_suite({**SET, "worlds": {**SET["worlds"], "episodes": 6}, "faults": ["none", "lidar_dropout_50"]})
    tasks, _ = expand_tasks(suite)
    eps = make_episodes(["corridor", "office"], 6, 3, ILEvalConfig())
    assert len(tasks) == 12
    for f in ("none", "lidar_dropout_50"):
        got = sorted((t["world_seed"], tuple(t["start"]), tuple(t["goal"])) for t in tasks if t["fault"] == f)
        assert got == sorted((e.world_seed, tuple(e.start), tuple(e.goal)) for e in eps)
    assert {t["cell"] for t in tasks} == {f"{k}/seed 3/dwa/{f}" for k in ("corridor", "office")
                                         for f in ("none", "lidar_dropout_50")}


def test_the_suite_drives_what_eval_il_drives(tmp_path):
    res = run_suite(parse_suite(SET, "s.yaml"), tmp_path, progress=False)
    assert res["rows"] == 2 and res["cells"] == 2
    import json

    recs = sorted((json.loads(line) for line in (tmp_path / "records.jsonl").read_text().splitlines()
                   if '"task"' in line), key=lambda r: r["world_seed"])
    cfg = ILEvalConfig(classic_controller="dwa")
    ref = sorted(evaluate(make_episodes(["corridor", "office"], 2, 3, cfg), "classic", None, cfg),
                 key=lambda r: r["world_seed"])
    for a, b in zip(recs, ref, strict=True):
        assert {k: a.get(k) for k in SAME} == {k: b.get(k) for k in SAME}
    html = (tmp_path / "report.html").read_text()
    assert "the 2 episodes of <code>lidarnav eval il</code> seed 3" in html
