"""`lidarnav eval compare`: paired success counts and McNemar's exact test over the same episodes."""

from __future__ import annotations

import json
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lidarnav.errors import CheckpointError
from lidarnav.eval.il_compare import compare, compare_text, load_eval, mcnemar_p

KINDS = ("corridor", "office", "hall")


def _records(success: list[bool]) -> list[dict]:
    return [
        {
            "episode": i,
            "kind": KINDS[i % 3],
            "world_seed": 1_000_000_000 + i,
            "start": [1.0 + i, 2.0, 0.1],
            "goal": [5.0, 6.0 + i, -0.2],
            "outcome": "success" if s else "collision",
            "success": bool(s),
        }
        for i, s in enumerate(success)
    ]


def _eval(success, model="m", **config) -> dict:
    return {"summary": {"model": model}, "config": {"time_base": 20.0, **config}, "records": _records(success)}


def _binom_two_sided(k: int, n: int) -> float:
    """Reference: sum of the probabilities of all outcomes no likelier than k (the exact two-sided test)."""
    pk = math.comb(n, k) / 2**n
    return min(1.0, sum(math.comb(n, j) / 2**n for j in range(n + 1) if math.comb(n, j) / 2**n <= pk * (1 + 1e-7)))


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 40), st.integers(0, 40))
def test_mcnemar_p_is_the_exact_binomial_test(a, b):
    p = mcnemar_p(a, b)
    assert p == pytest.approx(mcnemar_p(b, a)) and 0.0 < p <= 1.0
    if a + b:
        assert p == pytest.approx(_binom_two_sided(a, a + b), rel=1e-6)
    else:
        assert p == 1.0


def test_known_values():
    assert mcnemar_p(0, 6) == pytest.approx(2 / 64)
    assert mcnemar_p(3, 3) == pytest.approx(1.0)
    assert mcnemar_p(9, 20) < 0.07 < mcnemar_p(10, 19)


def test_compare_counts_the_discordant_episodes_per_kind():
    # 12 episodes: kinds cycle corridor/office/hall
    a = [True, True, True, False, True, False, True, True, False, False, True, True]
    b = [True, False, True, True, False, False, True, False, False, False, True, True]
    c = compare(_eval(a, "A.pt"), _eval(b, "B.pt"), "A", "B")
    assert (c["episodes"], c["both"], c["neither"], c["a_only"], c["b_only"]) == (12, 5, 3, 3, 1)
    assert c["success_a"] == round(8 / 12, 4) and c["success_b"] == 0.5
    assert c["p_value"] == pytest.approx(10 / 16, abs=1e-4) and c["config_differs"] == []
    assert (c["model_a"], c["model_b"]) == ("A.pt", "B.pt")
    # office = episodes 1, 4, 7, 10: A T T T T, B F F F T -> A only 3
    off = c["per_kind"]["office"]
    assert (off["episodes"], off["a_only"], off["b_only"], off["both"]) == (4, 3, 0, 1)
    assert off["p_value"] == pytest.approx(0.25)
    assert list(c["per_kind"]) == list(KINDS)
    text = compare_text(c)
    assert "office" in text and "0.2500" in text


def test_compare_is_order_independent_and_reports_setting_differences():
    a, b = [True, False] * 6, [False, True] * 6
    ea, eb = _eval(a), _eval(b, localization="odometry")
    eb["records"] = eb["records"][::-1]  # record order does not matter, episode identity does
    c = compare(ea, eb)
    assert (c["a_only"], c["b_only"]) == (6, 6) and c["config_differs"] == ["localization"]
    assert "evaluation settings that differ: localization" in compare_text(c)


@pytest.mark.parametrize("change", ["drop", "seed", "goal"])
def test_different_episodes_are_refused(change):
    a, b = _eval([True] * 9), _eval([True] * 9)
    if change == "drop":
        b["records"] = b["records"][:-1]
    elif change == "seed":
        b["records"][4]["world_seed"] += 1
    else:
        b["records"][4]["goal"][0] += 0.5
    with pytest.raises(CheckpointError, match="not the same episodes"):
        compare(a, b)


def test_duplicate_episode_refused():
    a = _eval([True] * 6)
    a["records"].append(dict(a["records"][0]))
    with pytest.raises(CheckpointError, match="appears twice"):
        compare(a, _eval([True] * 6), "A", "B")


@pytest.mark.parametrize(
    "text, msg",
    [
        ("{oops", "not JSON"),
        ('{"summary": {}}', "no 'records' list"),
        ('{"records": [{"episode": 0}]}', "record 0 lacks"),
    ],
)
def test_bad_files_named(tmp_path, text, msg):
    p = tmp_path / "x.json"
    p.write_text(text)
    with pytest.raises(CheckpointError, match=msg) as e:
        load_eval(p)
    assert "x.json" in str(e.value)
    with pytest.raises(CheckpointError, match="cannot read"):
        load_eval(tmp_path / "missing.json")


def test_cli_prints_table_then_one_json_line(tmp_path):
    from typer.testing import CliRunner

    from lidarnav.eval.cli_eval import eval_app

    pa, pb = tmp_path / "a.json", tmp_path / "b.json"
    pa.write_text(json.dumps(_eval([True] * 5 + [False])))
    pb.write_text(json.dumps(_eval([False] * 5 + [False])))
    res = CliRunner().invoke(eval_app, ["compare", str(pa), str(pb)])
    assert res.exit_code == 0, res.output
    last = json.loads(res.output.strip().splitlines()[-1])
    assert (last["a_only"], last["b_only"], last["p_value"]) == (5, 0, 0.0625)
    pb.write_text(json.dumps(_eval([True] * 3)))
    bad = CliRunner().invoke(eval_app, ["compare", str(pa), str(pb)])
    assert bad.exit_code != 0 and "not the same episodes" in bad.output
