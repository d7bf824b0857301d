"""Every episode evaluation reaches the one runner (lidarnav.eval.runner.run_tasks) with the backend its flags ask
for: ``--ray`` / ``--ray-address`` on ``eval obstacles``, ``eval explore`` and ``eval rl`` (issue 24). The runner's
own local-vs-Ray equality is tested in test_runner.py; here the wiring of each command."""

from __future__ import annotations

import pytest
from typer.testing import CliRunner

from lidarnav.cli import app


class _Reached(Exception):
    pass


@pytest.fixture
def seen(monkeypatch):
    got = {}

    def fake(tasks, fn, **kw):
        got.update(kw, n=len(tasks))
        raise _Reached

    monkeypatch.setattr("lidarnav.eval.runner.run_tasks", fake)
    return got


@pytest.mark.parametrize(
    "argv",
    [
        ["eval", "obstacles", "--episodes", "3", "--seed", "5"],
        ["eval", "explore", "--controller", "classic", "--kinds", "office", "--episodes", "3"],
    ],
    ids=["obstacles", "explore"],
)
@pytest.mark.parametrize(
    "flags, backend, address",
    [([], "local", None), (["--ray"], "ray", None), (["--ray-address", "ray://head:10001"], "ray", "ray://head:10001")],
)
def test_runner_backend_follows_the_flags(seen, argv, flags, backend, address):
    r = CliRunner().invoke(app, [*argv, *flags, "--workers", "2", "--json"])
    assert isinstance(r.exception, _Reached), r.output
    assert seen["backend"] == backend and seen["ray_address"] == address and seen["workers"] == 2 and seen["n"] == 3


def test_eval_rl_reaches_the_runner_with_ray(seen, monkeypatch, tmp_path):
    w = tmp_path / "td3.pt"
    w.write_bytes(b"not read")
    monkeypatch.setattr("lidarnav.learning.rl.weights.resolve_rl_weights", lambda m: w)
    monkeypatch.setattr("lidarnav.learning.rl.weights.load_actor", lambda p: (None, {"train": {"config": {}}}))
    r = CliRunner().invoke(app, ["eval", "rl", "--model", str(w), "--episodes", "5", "--chunk", "2", "--ray", "--json"])
    assert isinstance(r.exception, _Reached), r.output
    assert seen["backend"] == "ray" and seen["n"] == 3
