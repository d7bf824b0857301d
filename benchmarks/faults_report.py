"""One table from one or more ``lidarnav eval faults --out DIR`` runs (e.g. the controllers split over processes).

    python benchmarks/faults_report.py DIR [DIR ...] [--off OFFDIR ...]
    python benchmarks/faults_report.py --pair ONDIR OFFDIR [--pair ONDIR OFFDIR ...]
    python benchmarks/faults_report.py --versus ADIR BDIR [--versus ADIR BDIR ...]

Each DIR's finished cells (``DIR/cells/C__F.json``, written as each cell completes, so a run still going or cut
short counts what it finished; or the committed ``C__F.json.gz`` of ``benchmarks/results/judgement/NAME``) are
read; the runs must share seed, episodes and safety (checked). Prints a markdown
table success / **collision** per fault × controller, then per controller the pooled collisions over every cell
with the Wilson 95 % upper bound (0 collisions in n episodes is not "never": it bounds the rate below 3.7 / n) and
the collisions' faults; the last line is one JSON object. ``--off``: the runs without the monitor on the same
episodes (same seed, episodes and kinds, checked): the monitor's price on each controller's ``none`` cell, paired
episode by episode (the same world, start and goal, checked), with the discordant counts and McNemar's exact p.
``--pair``: the price alone, pooled over several seeds — each pair is a run with and one without the monitor on
the same episodes (checked as above); per controller the paired episodes of every pair are added up (McNemar on
the pooled discordant counts). The last line is one JSON object ``{"pooled": [...], "pairs": [...]}``.
``--versus``: two versions of the monitor (or of anything in the settings) on the same episodes — every cell the
two runs share, paired episode by episode (checked), success A / B, discordant counts, McNemar's exact p and
collisions; the last line one JSON object ``{"cells": [...]}``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from lidarnav.eval.stats import wilson_interval  # noqa: E402


def load_cells(dirs: list[Path]) -> tuple[dict, dict]:
    """{(controller, fault): records}, and the shared settings (seed, episodes, safety)."""
    cells: dict[tuple[str, str], list[dict]] = {}
    shared: dict | None = None
    import gzip

    for d in dirs:
        # a run's folder (DIR/cells/C__F.json), or committed records (benchmarks/results/judgement/NAME/C__F.json.gz)
        files = sorted((d / "cells").glob("*__*.json")) or sorted(d.glob("*__*.json.gz"))
        if not files:
            raise SystemExit(f"{d}: no finished cells under {d / 'cells'} (nor C__F.json.gz in {d})")
        for f in files:
            saved = json.loads(gzip.decompress(f.read_bytes()) if f.suffix == ".gz" else f.read_text())
            st = saved["settings"]
            cfg = {k: v for k, v in st["config"].items() if k not in ("fault", "classic_controller")}
            key = {"seed": st["seed"], "episodes": st["episodes"], "kinds": st["kinds"], "config": cfg}
            if shared is None:
                shared = key
            elif key != shared:
                raise SystemExit(f"{f}: settings {key} differ from the other runs' {shared}")
            ctrl, fault = f.name.removesuffix(".gz").removesuffix(".json").split("__", 1)
            cells[(ctrl, fault)] = saved["records"]
    return cells, shared or {}


def paired_price(on: list[dict], off: list[dict]) -> dict:
    """The monitor's price on one cell: success with and without it over the episodes both runs finished."""
    from lidarnav.eval.il_compare import mcnemar_p

    a, b = {r["episode"]: r for r in on}, {r["episode"]: r for r in off}
    common = sorted(set(a) & set(b))
    for e in common:
        if any(a[e][k] != b[e][k] for k in ("world_seed", "start", "goal")):
            raise SystemExit(f"episode {e}: the runs with and without the monitor drove different episodes")
    n = len(common)
    s_on = sum(bool(a[e]["success"]) for e in common)
    s_off = sum(bool(b[e]["success"]) for e in common)
    only_on = sum(bool(a[e]["success"]) and not b[e]["success"] for e in common)
    only_off = sum(bool(b[e]["success"]) and not a[e]["success"] for e in common)
    return {"episodes": n, "successes_on": s_on, "successes_off": s_off,
            "success_on": round(s_on / n, 4) if n else None,
            "success_off": round(s_off / n, 4) if n else None,
            "price_points": round(100.0 * (s_off - s_on) / n, 2) if n else None, "only_on": only_on,
            "only_off": only_off, "p": round(mcnemar_p(only_on, only_off), 4),
            "collisions_on": sum(a[e]["outcome"] == "collision" for e in common),
            "collisions_off": sum(b[e]["outcome"] == "collision" for e in common)}  # fmt: skip


def pooled_price(pairs: list[tuple[Path, Path]]) -> dict:
    """The monitor's price per controller over several (on, off) run pairs, each on its own episodes."""
    from lidarnav.eval.il_compare import mcnemar_p

    per: dict[str, list[dict]] = {}
    seeds = []
    for on_dir, off_dir in pairs:
        on, s_on = load_cells([on_dir])
        off, s_off = load_cells([off_dir])
        same = ("seed", "episodes", "kinds")
        if any(s_on.get(k) != s_off.get(k) for k in same) or not s_on.get("config", {}).get("safety") or \
                s_off.get("config", {}).get("safety"):
            raise SystemExit(f"--pair {on_dir} {off_dir}: not a run with and one without the monitor on the same "
                             f"episodes ({[s_on.get(k) for k in same]} vs {[s_off.get(k) for k in same]})")
        seeds.append(s_on.get("seed"))
        for (c, f), recs in on.items():
            if f == "none" and (c, "none") in off:
                per.setdefault(c, []).append({"seed": s_on.get("seed"), **paired_price(recs, off[(c, "none")])})
    if len(set(seeds)) != len(seeds):
        raise SystemExit(f"--pair: seed given twice ({seeds}): the pairs must be different episodes")
    pooled = []
    for c, rows in per.items():
        n = sum(r["episodes"] for r in rows)
        on_s = sum(r["successes_on"] for r in rows)
        off_s = sum(r["successes_off"] for r in rows)
        a, b = sum(r["only_on"] for r in rows), sum(r["only_off"] for r in rows)
        pooled.append({"controller": c, "seeds": [r["seed"] for r in rows], "episodes": n,
                       "success_on": round(on_s / n, 4), "success_off": round(off_s / n, 4),
                       "price_points": round(100.0 * (off_s - on_s) / n, 2), "only_on": a, "only_off": b,
                       "p": round(mcnemar_p(a, b), 4), "collisions_on": sum(r["collisions_on"] for r in rows),
                       "collisions_off": sum(r["collisions_off"] for r in rows)})  # fmt: skip
    print("| controller | seeds | paired episodes | success, monitor on | off | price (points) | only on / only off "
          "| McNemar p | collisions on / off |")
    print("|---|---|---:|---:|---:|---:|---|---:|---|")
    for p in pooled:
        print(f"| {p['controller']} | {', '.join(map(str, p['seeds']))} | {p['episodes']} | {p['success_on']:.3f} | "
              f"{p['success_off']:.3f} | {p['price_points']:+.2f} | {p['only_on']} / {p['only_off']} | "
              f"{p['p']:.3f} | {p['collisions_on']} / {p['collisions_off']} |")
    out = {"pooled": pooled, "pairs": [{"on": str(a), "off": str(b)} for a, b in pairs]}
    print(json.dumps(out))
    return out


def versus(pairs: list[tuple[Path, Path]]) -> dict:
    """Two runs on the same episodes (seed, episodes per cell and kinds checked), every shared cell paired."""
    rows = []
    for a_dir, b_dir in pairs:
        a, s_a = load_cells([a_dir])
        b, s_b = load_cells([b_dir])
        same = ("seed", "episodes", "kinds")
        if any(s_a.get(k) != s_b.get(k) for k in same):
            raise SystemExit(f"--versus {a_dir} {b_dir}: not the same episodes "
                             f"({[s_a.get(k) for k in same]} vs {[s_b.get(k) for k in same]})")
        for key in sorted(set(a) & set(b)):
            p = paired_price(a[key], b[key])
            rows.append({"controller": key[0], "fault": key[1], "a": str(a_dir), "b": str(b_dir),
                         "episodes": p["episodes"], "success_a": p["success_on"], "success_b": p["success_off"],
                         "b_minus_a_points": p["price_points"], "only_a": p["only_on"], "only_b": p["only_off"],
                         "p": p["p"], "collisions_a": p["collisions_on"], "collisions_b": p["collisions_off"]})
    print("| controller | fault | paired episodes | success A | B | B − A (points) | only A / only B | McNemar p "
          "| collisions A / B |")
    print("|---|---|---:|---:|---:|---:|---|---:|---|")
    for r in rows:
        print(f"| {r['controller']} | `{r['fault']}` | {r['episodes']} | {r['success_a']:.2f} | {r['success_b']:.2f} "
              f"| {r['b_minus_a_points']:+.1f} | {r['only_a']} / {r['only_b']} | {r['p']:.2f} | "
              f"{r['collisions_a']} / {r['collisions_b']} |")
    out = {"cells": rows}
    print(json.dumps(out))
    return out


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dirs", nargs="*", type=Path)
    ap.add_argument("--off", nargs="+", type=Path, default=None,
                    help="runs without the monitor on the same episodes: the price on their `none` cells")
    ap.add_argument("--pair", nargs=2, type=Path, action="append", metavar=("ONDIR", "OFFDIR"),
                    help="the price pooled over seeds: a run with and one without the monitor (repeat per seed)")
    ap.add_argument("--versus", nargs=2, type=Path, action="append", metavar=("ADIR", "BDIR"),
                    help="two runs on the same episodes, every shared cell paired (repeat per pair)")
    args = ap.parse_args(argv)
    if args.versus:
        if args.dirs or args.off or args.pair:
            raise SystemExit("--versus takes no other run directories")
        return versus([tuple(p) for p in args.versus])
    if args.pair:
        if args.dirs or args.off:
            raise SystemExit("--pair takes no other run directories")
        return pooled_price([tuple(p) for p in args.pair])
    if not args.dirs:
        raise SystemExit("give run directories (or --pair ONDIR OFFDIR)")
    cells, shared = load_cells(args.dirs)
    from lidarnav.eval.faults import cell_summary, fault_controllers
    from lidarnav.sim.faults import FAULTS

    order_c = [c for c in fault_controllers() if any(k[0] == c for k in cells)]
    order_f = [f for f in FAULTS if any(k[1] == f for k in cells)]
    safety = bool(shared.get("config", {}).get("safety"))
    print(f"episodes per cell {shared.get('episodes')}, seed {shared.get('seed')}, "
          f"safety {'on' if safety else 'off'}; cells: success / collision")
    print("| fault | " + " | ".join(order_c) + " |")
    print("|---|" + "---|" * len(order_c))
    for f in order_f:
        row = []
        for c in order_c:
            recs = cells.get((c, f))
            if recs is None:
                row.append("–")
                continue
            cs = cell_summary(recs)
            row.append(f"{cs['success']:.2f} / **{cs['collision']:.2f}**")
        print(f"| `{f}` | " + " | ".join(row) + " |")
    summary = []
    for c in order_c:
        recs = [(f, r) for (cc, f), rr in cells.items() if cc == c for r in rr]
        hits = [f for f, r in recs if r["outcome"] == "collision"]
        n = len(recs)
        hi = wilson_interval(len(hits), n)[1]
        summary.append({"controller": c, "episodes": n, "cells": sum(1 for k in cells if k[0] == c),
                        "collisions": len(hits), "collision_upper95": round(hi, 4), "collision_faults": sorted(hits),
                        "success": cell_summary([r for _, r in recs])["success"]})
    print("\n| controller | cells | episodes | collisions | rate ≤ (95 %) | faults of the collisions |")
    print("|---|---:|---:|---:|---:|---|")
    for s in summary:
        print(f"| {s['controller']} | {s['cells']} | {s['episodes']} | {s['collisions']} | "
              f"{s['collision_upper95']:.4f} | {', '.join(s['collision_faults']) or '–'} |")
    total = sum(s["episodes"] for s in summary)
    hits = sum(s["collisions"] for s in summary)
    out = {"settings": shared, "controllers": summary, "episodes": total, "collisions": hits,
           "collision_upper95": round(wilson_interval(hits, total)[1], 5) if total else None}
    print(f"\nall: {hits} collisions in {total} episodes (95 % upper bound {out['collision_upper95']})")
    if args.off:
        off_cells, off_shared = load_cells(args.off)
        same = ("seed", "episodes", "kinds")
        if any(off_shared.get(k) != shared.get(k) for k in same):
            raise SystemExit(f"--off runs {[off_shared.get(k) for k in same]} are not the same episodes as "
                             f"{[shared.get(k) for k in same]} (seed, episodes, kinds)")
        price = []
        for c in order_c:
            if (c, "none") in cells and (c, "none") in off_cells:
                price.append({"controller": c, **paired_price(cells[(c, "none")], off_cells[(c, "none")])})
        print("\nthe monitor's price without faults (paired episodes):\n")
        print("| controller | paired episodes | success, monitor on | off | price (points) | only on / only off | "
              "McNemar p | collisions on / off |")
        print("|---|---:|---:|---:|---:|---|---:|---|")
        for p in price:
            print(f"| {p['controller']} | {p['episodes']} | {p['success_on']:.2f} | {p['success_off']:.2f} | "
                  f"{p['price_points']:+.1f} | {p['only_on']} / {p['only_off']} | {p['p']:.2f} | "
                  f"{p['collisions_on']} / {p['collisions_off']} |")
        out["price"] = price
    print(json.dumps(out))
    return out


if __name__ == "__main__":
    main()
