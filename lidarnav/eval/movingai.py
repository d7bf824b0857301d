"""MovingAI grid benchmark: run the scenarios of a ``.map`` / ``.map.scen`` pair with a grid planner and
compare the path lengths with the published optimal ones (8-connected, diagonal sqrt(2), no corner cutting).

``run_movingai(map, scen, "astar")`` gives one map's figures; :func:`verify_movingai` runs every map under a
data folder with several planners and adds the improved-A* vs A* ratios. From the shell::

    python -m lidarnav.eval.movingai                 # every 10th scenario of every map, both planners
    python -m lidarnav.eval.movingai --all --json    # all scenarios; JSON summary as the last line

A problem counts as an optimal match when ``|length - optimal| <= 1e-4 * optimal`` (the dao files print
five or six significant digits).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from lidarnav.errors import ConfigError, WorldFileError
from lidarnav.planning.astar import astar, dijkstra, improved_astar
from lidarnav.world.importers import load_movingai_grid, load_movingai_scen

REL_TOL = 1e-4

PLANNERS: dict[str, Callable] = {"astar": astar, "dijkstra": dijkstra, "improved_astar": improved_astar}


def planner_fn(name: str) -> Callable:
    """The planner function for ``name`` ("astar", "dijkstra", "improved_astar"; "-" works for "_")."""
    key = str(name).replace("-", "_")
    if key not in PLANNERS:
        raise ConfigError(f"unknown planner {name!r}; known: {', '.join(PLANNERS)}")
    return PLANNERS[key]


def is_match(length: float, optimal: float, rel_tol: float = REL_TOL) -> bool:
    return bool(math.isfinite(length) and abs(length - optimal) <= rel_tol * optimal)


def movingai_maps(root=None) -> list[tuple[Path, Path]]:
    """(map, scen) pairs found under ``root`` (default: ``<data>/movingai``), sorted by path."""
    if root is None:
        from lidarnav.data import data_path

        root = data_path("movingai")
    root = Path(root)
    if not root.is_dir():
        raise ConfigError(f"MovingAI folder not found: {root}")
    pairs = []
    for m in sorted(root.rglob("*.map")):
        scen = m.with_name(m.name + ".scen")
        if scen.is_file():
            pairs.append((m, scen))
    return pairs


def select_indices(n: int, limit: int | None = None, step: int = 1) -> np.ndarray:
    """Indices of the scenarios to run: every ``step``-th, then at most ``limit`` of those spread evenly over
    the file (scenario files are sorted by bucket, so a spread keeps every path length represented)."""
    if step < 1:
        raise ConfigError(f"step must be >= 1, got {step}")
    idx = np.arange(0, n, step)
    if limit is not None:
        if limit < 1:
            raise ConfigError(f"limit must be >= 1, got {limit}")
        if idx.size > limit:
            idx = idx[np.unique(np.round(np.linspace(0, idx.size - 1, limit)).astype(int))]
    return idx


_WARM: set[str] = set()


def _warm_up(fn: Callable) -> None:
    """Load the compiled kernels once so the first timed problem does not pay for it."""
    if fn.__name__ in _WARM:
        return
    g = np.zeros((4, 4), dtype=bool)
    fn(g, (0, 0), (3, 3))
    _WARM.add(fn.__name__)


def _summary(name: str, planner: str, lengths, optimal, ms, expansions, reasons, problems: int) -> dict:
    lengths = np.asarray(lengths, dtype=float)
    optimal = np.asarray(optimal, dtype=float)
    ms = np.asarray(ms, dtype=float)
    expansions = np.asarray(expansions, dtype=float)
    solved = np.isfinite(lengths)
    matches = int(sum(is_match(a, b) for a, b in zip(lengths, optimal, strict=True)))
    ok = solved & (optimal > 0)
    ratio = lengths[ok] / optimal[ok]
    return {
        "map": name,
        "planner": planner,
        "problems": int(problems),
        "solved": int(solved.sum()),
        "optimal_matches": matches,
        "match_rate": matches / problems if problems else math.nan,
        "mean_length_ratio": float(ratio.mean()) if ratio.size else math.nan,
        "max_length_ratio": float(ratio.max()) if ratio.size else math.nan,
        "median_ms": float(np.median(ms)) if ms.size else math.nan,
        "mean_ms": float(ms.mean()) if ms.size else math.nan,
        "p95_ms": float(np.percentile(ms, 95)) if ms.size else math.nan,
        "total_s": float(ms.sum() / 1e3),
        "median_expansions": float(np.median(expansions)) if expansions.size else math.nan,
        "mean_expansions": float(expansions.mean()) if expansions.size else math.nan,
        "failures": reasons[:5],
    }


def run_movingai(
    map_path,
    scen_path=None,
    planner: str | Callable = "astar",
    limit: int | None = None,
    *,
    step: int = 1,
    indices: Sequence[int] | None = None,
    details: bool = False,
    **planner_kw,
) -> dict:
    """Run the scenarios of one MovingAI map with ``planner`` and summarise.

    ``scen_path`` defaults to ``<map>.scen``. ``limit`` / ``step`` pick a subset (:func:`select_indices`);
    ``indices`` picks the scenarios explicitly. Returns ``problems``, ``solved``, ``optimal_matches``,
    ``match_rate``, ``mean_length_ratio`` / ``max_length_ratio`` (ours / optimal over problems with a
    positive optimum), ``median_ms`` / ``mean_ms`` / ``p95_ms`` (planner wall time per problem, grid
    preparation included), ``median_expansions`` / ``mean_expansions`` and the first few failure reasons;
    with ``details`` also the per-problem ``indices``, ``lengths``, ``optimal``, ``ms`` and ``expansions``.
    """
    map_path = Path(map_path)
    scen_path = Path(scen_path) if scen_path is not None else map_path.with_name(map_path.name + ".scen")
    fn = planner_fn(planner) if isinstance(planner, str) else planner
    pname = planner.replace("-", "_") if isinstance(planner, str) else getattr(planner, "__name__", "planner")
    grid = load_movingai_grid(map_path)
    scens = load_movingai_scen(scen_path)
    h, w = grid.shape
    if scens and (scens[0]["width"] != w or scens[0]["height"] != h):
        raise WorldFileError(
            scen_path, "line 2", f"scenario map is {scens[0]['width']} x {scens[0]['height']}, the map {w} x {h}"
        )
    idx = np.asarray(indices, dtype=int) if indices is not None else select_indices(len(scens), limit, step)
    _warm_up(fn)
    lengths, optimal, ms, expansions, reasons = [], [], [], [], []
    for i in idx:
        s = scens[int(i)]
        t0 = time.perf_counter()
        res = fn(grid, (s["sx"], s["sy"]), (s["gx"], s["gy"]), **planner_kw)
        dt = (time.perf_counter() - t0) * 1e3
        lengths.append(res.length if res.success else math.inf)
        optimal.append(s["optimal_length"])
        ms.append(dt)
        expansions.append(res.expansions)
        if not res.success:
            reasons.append(f"scenario {int(i)}: {res.reason}")
    out = _summary(map_path.stem, pname, lengths, optimal, ms, expansions, reasons, len(idx))
    out["map_path"] = str(map_path)
    out["scenarios_in_file"] = len(scens)
    if details:
        out.update(
            indices=[int(i) for i in idx],
            lengths=[float(v) for v in lengths],
            optimal=[float(v) for v in optimal],
            ms=[float(v) for v in ms],
            expansions=[int(v) for v in expansions],
        )
    return out


def verify_movingai(
    root=None,
    planners: Sequence[str] = ("astar", "improved_astar"),
    limit: int | None = None,
    step: int = 1,
    progress: Callable[[str], None] | None = None,
) -> dict:
    """Every map under ``root`` with every planner; per map also the improved-A* / A* ratios (mean per-problem
    length ratio, ratio of the median times and the median per-problem time ratio)."""
    rows = []
    for m, scen in movingai_maps(root):
        per = {}
        for p in planners:
            t0 = time.perf_counter()
            r = run_movingai(m, scen, p, limit, step=step, details=True)
            per[p] = r
            if progress:
                progress(
                    f"{m.stem:16s} {p:15s} {r['problems']:6d} problems  {r['optimal_matches']:6d} optimal  "
                    f"ratio {r['mean_length_ratio']:.4f}  median {r['median_ms']:.3f} ms  "
                    f"({time.perf_counter() - t0:.1f} s)"
                )
        row = {"map": m.stem, "path": str(m)}
        for p, r in per.items():
            row[p] = {k: v for k, v in r.items() if k not in ("indices", "lengths", "optimal", "ms", "expansions")}
        if "astar" in per and "improved_astar" in per:
            a, b = per["astar"], per["improved_astar"]
            la, lb = np.asarray(a["lengths"]), np.asarray(b["lengths"])
            ok = np.isfinite(la) & np.isfinite(lb) & (la > 0)
            ta, tb = np.asarray(a["ms"]), np.asarray(b["ms"])
            row["improved_vs_astar"] = {
                "mean_length_ratio": float((lb[ok] / la[ok]).mean()) if ok.any() else math.nan,
                "median_time_ratio": float(b["median_ms"] / a["median_ms"]) if a["median_ms"] > 0 else math.nan,
                "median_per_problem_time_ratio": float(np.median(tb / ta)),
                "total_time_ratio": float(tb.sum() / ta.sum()) if ta.sum() > 0 else math.nan,
                "expansion_ratio": float(np.sum(b["expansions"]) / max(1, np.sum(a["expansions"]))),
            }
        rows.append(row)
    summary = {}
    for p in planners:
        rs = [r[p] for r in rows]
        summary[p] = {
            "problems": sum(r["problems"] for r in rs),
            "optimal_matches": sum(r["optimal_matches"] for r in rs),
            "solved": sum(r["solved"] for r in rs),
        }
    return {"maps": rows, "summary": summary, "step": step, "limit": limit}


def format_table(result: dict) -> str:
    """A text table of :func:`verify_movingai`'s result."""
    lines = []
    hdr = (
        f"{'map':16s} {'problems':>8s} {'A* opt':>8s} {'A* ms':>8s} {'A* exp':>9s} "
        f"{'imp ratio':>9s} {'imp ms':>8s} {'imp/A* t':>8s} {'imp/A* len':>10s}"
    )
    lines.append(hdr)
    lines.append("-" * len(hdr))
    for r in result["maps"]:
        a = r.get("astar", {})
        b = r.get("improved_astar", {})
        c = r.get("improved_vs_astar", {})
        lines.append(
            f"{r['map']:16s} {a.get('problems', 0):8d} {a.get('optimal_matches', 0):8d} "
            f"{a.get('median_ms', math.nan):8.3f} {a.get('median_expansions', math.nan):9.0f} "
            f"{b.get('mean_length_ratio', math.nan):9.4f} {b.get('median_ms', math.nan):8.3f} "
            f"{c.get('median_time_ratio', math.nan):8.2f} {c.get('mean_length_ratio', math.nan):10.4f}"
        )
    for p, s in result["summary"].items():
        lines.append(f"{p}: {s['optimal_matches']} / {s['problems']} optimal, {s['solved']} solved")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(prog="python -m lidarnav.eval.movingai", description=__doc__.split("\n")[0])
    ap.add_argument("--root", default=None, help="folder with the .map / .map.scen files (default: <data>/movingai)")
    ap.add_argument("--all", action="store_true", help="every scenario (default: every 10th)")
    ap.add_argument("--step", type=int, default=10, help="run every STEP-th scenario (default 10)")
    ap.add_argument("--limit", type=int, default=None, help="at most LIMIT scenarios per map")
    ap.add_argument("--planners", default="astar,improved_astar", help="comma-separated planner names")
    ap.add_argument("--json", action="store_true", help="print only the JSON result")
    a = ap.parse_args(argv)
    step = 1 if a.all else a.step
    planners = [p.strip().replace("-", "_") for p in a.planners.split(",") if p.strip()]
    for p in planners:
        planner_fn(p)
    t0 = time.perf_counter()
    prog = None if a.json else (lambda s: print(s, flush=True))
    res = verify_movingai(a.root, planners, a.limit, step, progress=prog)
    res["wall_s"] = time.perf_counter() - t0
    if not a.json:
        print()
        print(format_table(res))
        print(f"wall time {res['wall_s']:.1f} s")
    print(json.dumps(res))
    return res


if __name__ == "__main__":
    main(sys.argv[1:])
