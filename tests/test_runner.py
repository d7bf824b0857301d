"""lidarnav.eval.runner: task order, resume from the record file, and the same records locally, in a process pool
and on Ray (issue 24)."""

from __future__ import annotations

import json

import pytest

from lidarnav.errors import CheckpointError, ConfigError
from lidarnav.eval.runner import run_tasks, strip_wall, task_key, task_sha

CALLS: list[str] = []


def _square(spec: dict) -> dict:
    CALLS.append(spec["key"])
    if spec.get("fail"):
        raise RuntimeError(f"task {spec['key']} fails")
    return {"value": spec["x"] ** 2, "wall_s": 0.001 * spec["x"]}


def _tasks(n: int, fail_at: int | None = None) -> list[dict]:
    return [{"key": f"t{i:02d}", "x": i, **({"fail": True} if i == fail_at else {})} for i in range(n)]


def test_records_in_task_order_with_key_and_hash():
    CALLS.clear()
    tasks = _tasks(5)[::-1]
    recs = run_tasks(tasks, _square, progress=False)
    assert [r["task"] for r in recs] == [t["key"] for t in tasks]
    assert [r["value"] for r in recs] == [t["x"] ** 2 for t in tasks]
    assert all(r["task_sha256"] == task_sha(t) for r, t in zip(recs, tasks, strict=True))
    assert task_key({"x": 1}) == task_sha({"x": 1})[:16]  # a spec without "key" is keyed by its hash
    assert strip_wall(recs[0]) == {"task": "t04", "task_sha256": task_sha(tasks[0]), "value": 16}


def test_bad_arguments():
    with pytest.raises(ConfigError, match="distinct"):
        run_tasks([{"key": "a", "x": 1}, {"key": "a", "x": 2}], _square, progress=False)
    with pytest.raises(ConfigError, match="backend"):
        run_tasks(_tasks(1), _square, backend="dask", progress=False)
    with pytest.raises(ConfigError, match="workers"):
        run_tasks(_tasks(1), _square, workers=0, progress=False)


def test_resume_skips_finished_tasks(tmp_path):
    side = tmp_path / "records.jsonl"
    CALLS.clear()
    with pytest.raises(RuntimeError, match="t03 fails"):
        run_tasks(_tasks(6, fail_at=3), _square, record_file=side, header={"what": "squares"}, progress=False)
    assert CALLS == ["t00", "t01", "t02", "t03"]
    lines = side.read_text().splitlines()
    assert json.loads(lines[0])["header"] == {"runner": "lidarnav-runner/1", "what": "squares"}
    assert [json.loads(ln)["task"] for ln in lines[1:]] == ["t00", "t01", "t02"]
    CALLS.clear()
    seen = []
    recs = run_tasks(_tasks(6), _square, record_file=side, header={"what": "squares"}, progress=False,
                     on_record=lambda r, done, total: seen.append((r["task"], done, total)))
    assert CALLS == ["t03", "t04", "t05"]  # the finished ones came from the file
    assert seen == [("t03", 4, 6), ("t04", 5, 6), ("t05", 6, 6)]
    assert [r["value"] for r in recs] == [i * i for i in range(6)]
    # a task whose spec changed runs again; the others are still taken from the file
    CALLS.clear()
    changed = _tasks(6)
    changed[1]["x"] = 10
    recs = run_tasks(changed, _square, record_file=side, header={"what": "squares"}, progress=False)
    assert CALLS == ["t01"] and recs[1]["value"] == 100
    # another evaluation's record file is refused, not mixed in
    with pytest.raises(CheckpointError, match="what"):
        run_tasks(_tasks(6), _square, record_file=side, header={"what": "cubes"}, progress=False)


def _suite_tasks(n: int = 2) -> list[dict]:
    from lidarnav.eval.suite import expand_tasks, parse_suite

    suite = parse_suite({"worlds": {"kinds": ["cluttered"], "seeds": [11]}, "controllers": ["dwa"],
                         "episodes_per_cell": n})
    return expand_tasks(suite)[0]


def test_process_pool_gives_the_same_records():
    from lidarnav.eval.suite import run_suite_task

    tasks = _suite_tasks(2)
    one = run_tasks(tasks, run_suite_task, progress=False)
    two = run_tasks(tasks[::-1], run_suite_task, workers=2, progress=False)[::-1]
    assert [strip_wall(r) for r in one] == [strip_wall(r) for r in two]
    assert all(len(r["trajectory"]) > 2 for r in one)


@pytest.mark.slow
def test_ray_gives_the_same_records():
    pytest.importorskip("ray")
    import ray

    from lidarnav.data import data_path
    from lidarnav.eval.barn import run_barn
    from lidarnav.eval.il_eval import ILEvalConfig, evaluate, make_episodes
    from lidarnav.eval.suite import run_suite_task

    tasks = _suite_tasks(2)
    local = run_tasks(tasks, run_suite_task, progress=False)
    # the evaluations that go through the runner: paper-000 episodes (here the classic navigator, short legs) and
    # BARN trials, when the data is there
    cfg = ILEvalConfig(max_leg=5.0)
    eps = make_episodes(["corridor"], 2, 5, cfg)
    il_local = evaluate(eps, "classic", None, cfg)
    barn_dir = data_path("barn")
    barn = (barn_dir / "worlds" / "world_1.world.gz").exists()
    barn_local = run_barn(barn_dir, trials=2, worlds="1")["records"] if barn else []
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        remote = run_tasks(tasks, run_suite_task, backend="ray", progress=False)
        il_ray = evaluate(eps, "classic", None, cfg, workers=2, backend="ray")
        barn_ray = run_barn(barn_dir, trials=2, worlds="1", backend="ray", workers=2) if barn else None
    finally:
        ray.shutdown()
    assert [strip_wall(r) for r in local] == [strip_wall(r) for r in remote]
    assert [strip_wall(r) for r in il_local] == [strip_wall(r) for r in il_ray]
    assert [r["task"] for r in il_ray] == ["0", "1"] and all(r["outcome"] == "success" for r in il_ray)
    if barn:
        assert barn_ray["backend"] == "ray (local)" and [r["task"] for r in barn_ray["records"]] == ["1/0", "1/1"]
        assert [strip_wall(r) for r in barn_local] == [strip_wall(r) for r in barn_ray["records"]]
