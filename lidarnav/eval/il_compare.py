"""Paired comparison of two closed-loop evaluations on the same episodes (``lidarnav eval compare A.json B.json``).

Two controllers judged on the same episodes (the same evaluation seed, kinds and count) differ only where one
succeeds and the other does not. Comparing the two success rates as if they were independent samples throws
that pairing away: on 150 episodes two models at 0.93 and 0.94 have overlapping 95 % intervals whatever they
do, while the episodes they split can still say which is better. This module counts the discordant episodes
(A succeeds and B fails: ``a_only``; the converse: ``b_only``) and gives McNemar's exact test — the two-sided
binomial test of ``a_only`` out of ``a_only + b_only`` at 1/2 (``scipy.stats.binomtest``) — overall and per world
kind. The inputs are the ``--out`` files of ``lidarnav eval il`` (summary, config, per-episode records); episodes
are matched by index, kind, world seed, start and goal, and files that do not hold the same episodes are refused.
"""

from __future__ import annotations

import json
from pathlib import Path

from lidarnav.errors import CheckpointError

_KEY = ("episode", "kind", "world_seed", "start", "goal")


def load_eval(path) -> dict:
    """An ``lidarnav eval il --out`` file: ``{"summary", "config", "records"}``, each record with the episode
    identity and ``success``; anything else is refused naming the file and what is wrong."""
    path = Path(path)
    try:
        d = json.loads(path.read_text())
    except OSError as e:
        raise CheckpointError(f"{path}: cannot read ({e})") from e
    except json.JSONDecodeError as e:
        raise CheckpointError(f"{path}: not JSON ({e.msg} at line {e.lineno})") from e
    if not isinstance(d, dict) or not isinstance(d.get("records"), list):
        raise CheckpointError(f"{path}: no 'records' list; expected the --out file of `lidarnav eval il`")
    for i, r in enumerate(d["records"]):
        missing = [k for k in (*_KEY, "success") if not isinstance(r, dict) or k not in r]
        if missing:
            raise CheckpointError(f"{path}: record {i} lacks {', '.join(missing)}")
    return d


def _identity(r: dict) -> tuple:
    return tuple(json.dumps(r[k]) for k in _KEY)


def mcnemar_p(a_only: int, b_only: int) -> float:
    """Two-sided exact McNemar p-value: binomial test of a_only of the a_only + b_only discordant pairs at 1/2."""
    n = int(a_only) + int(b_only)
    if n == 0:
        return 1.0
    from scipy.stats import binomtest

    return float(binomtest(int(a_only), n, 0.5).pvalue)


def _paired(pairs: list[tuple[dict, dict]]) -> dict:
    a_only = sum(1 for a, b in pairs if a["success"] and not b["success"])
    b_only = sum(1 for a, b in pairs if b["success"] and not a["success"])
    n = len(pairs)
    return {
        "episodes": n,
        "success_a": round(sum(1 for a, _ in pairs if a["success"]) / n, 4) if n else 0.0,
        "success_b": round(sum(1 for _, b in pairs if b["success"]) / n, 4) if n else 0.0,
        "both": sum(1 for a, b in pairs if a["success"] and b["success"]),
        "neither": sum(1 for a, b in pairs if not a["success"] and not b["success"]),
        "a_only": a_only,
        "b_only": b_only,
        "p_value": round(mcnemar_p(a_only, b_only), 4),
    }


def compare(a: dict, b: dict, name_a: str = "A", name_b: str = "B") -> dict:
    """Paired success comparison of two loaded evaluations (:func:`load_eval`) over the same episodes."""
    ra = {_identity(r): r for r in a["records"]}
    rb = {_identity(r): r for r in b["records"]}
    if len(ra) != len(a["records"]) or len(rb) != len(b["records"]):
        raise CheckpointError(f"{name_a if len(ra) != len(a['records']) else name_b}: an episode appears twice")
    if ra.keys() != rb.keys():
        only_a = sorted(ra.keys() - rb.keys(), key=lambda k: int(k[0]))
        only_b = sorted(rb.keys() - ra.keys(), key=lambda k: int(k[0]))
        first = (only_a or only_b)[0]
        raise CheckpointError(
            f"{name_a} and {name_b} are not the same episodes: {len(ra)} vs {len(rb)} records, {len(only_a)} only in "
            f"{name_a}, {len(only_b)} only in {name_b} (first: episode {first[0]}, {json.loads(first[1])} world "
            f"{first[2]}); evaluate both with the same --seed, --kinds and --episodes"
        )
    keys = sorted(ra, key=lambda k: int(k[0]))
    pairs = [(ra[k], rb[k]) for k in keys]
    out = {"a": name_a, "b": name_b, **_paired(pairs), "per_kind": {}}
    for kind in dict.fromkeys(r["kind"] for r, _ in pairs):
        out["per_kind"][kind] = _paired([(x, y) for x, y in pairs if x["kind"] == kind])
    ca, cb = a.get("config") or {}, b.get("config") or {}
    out["config_differs"] = sorted(k for k in set(ca) | set(cb) if ca.get(k) != cb.get(k))
    for side, d in (("model_a", a), ("model_b", b)):
        s = d.get("summary") or {}
        out[side] = s.get("model") or s.get("controller")
    return out


def compare_text(c: dict) -> str:
    """The comparison as a table: one row per kind and one for all episodes."""
    rows = [("all", c)] + list(c["per_kind"].items())
    lines = [
        f"A = {c['a']} ({c.get('model_a')}), B = {c['b']} ({c.get('model_b')})",
        f"{'kind':<10} {'episodes':>8} {'A':>7} {'B':>7} {'both':>5} {'neither':>7} {'A only':>6} {'B only':>6} "
        f"{'p (McNemar)':>11}",
    ]
    for k, r in rows:
        lines.append(
            f"{k:<10} {r['episodes']:>8} {r['success_a']:>7.3f} {r['success_b']:>7.3f} {r['both']:>5} "
            f"{r['neither']:>7} {r['a_only']:>6} {r['b_only']:>6} {r['p_value']:>11.4f}"
        )
    if c["config_differs"]:
        lines.append(f"evaluation settings that differ: {', '.join(c['config_differs'])}")
    return "\n".join(lines)
