"""``lidarnav bench optimizers`` (paper 001 Fig. 6): last line JSON with a final fitness per algorithm, the PNG."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from lidarnav.cli import app


@pytest.mark.slow
def test_bench_optimizers_json_and_figure(tmp_path):
    args = ["bench", "optimizers", "--seeds", "2", "--population", "4", "--iterations", "2", "--sweeps", "2"]
    res = CliRunner().invoke(app, [*args, "--out", str(tmp_path), "--json"])
    assert res.exit_code == 0, res.output
    line = json.loads(res.output.strip().splitlines()[-1])
    for alg in ("bd-goa", "goa", "pso", "boa", "aco"):
        assert 0 < line[alg] == line["mean"][alg] < 0.3  # metres, under the truncation cap
        assert line["std"][alg] >= 0
        assert line["distortion_m"][alg] < line["distortion_raw_m"]
    assert line["seeds"] == 2
    assert (tmp_path / "fig6_fitness_vs_iteration.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    full = json.loads((tmp_path / "bench_optimizers.json").read_text())
    assert len(full["algorithms"]["goa"]["history_mean"]) == 3
    assert full["settings"]["evaluations_per_run"] == 12


def test_bench_optimizers_bad_kind_is_a_clear_error():
    res = CliRunner().invoke(app, ["bench", "optimizers", "--kind", "moon", "--seeds", "1"])
    assert res.exit_code == 2 and "moon" in res.output
