"""Two leave-kind-out recipes on the same unseen episodes, paired (issue 26).

    python benchmarks/lko_paired.py out/il_lko/baseline out/il_lko/dagger

Reads each recipe's ``matrix.json`` (its kinds, eval seed and DAgger rounds) and the outcome lists of its unseen
cells (``eval/<fold>[_r<R>]__<kind>.json``), which are in episode order: the two recipes must share the eval section,
so cell i of a column is the same episode in both. Prints a table per held-out kind and the pooled rates with
Wilson intervals, the discordant pairs and McNemar's exact p; the last line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from lidarnav.eval.il_compare import mcnemar_p  # noqa: E402
from lidarnav.eval.stats import wilson_interval  # noqa: E402


def cells(recipe: Path) -> tuple[dict, dict]:
    m = json.loads((recipe / "matrix.json").read_text())
    r = int(m.get("dagger_rounds", 0))
    out = {}
    for k in m["kinds"]:
        name = f"no_{k}" if r == 0 else f"no_{k}_r{r}"
        out[k] = json.loads((recipe / "eval" / f"{name}__{k}.json").read_text())["outcomes"]
    return m, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("a", type=Path)
    ap.add_argument("b", type=Path)
    args = ap.parse_args()
    ma, ca = cells(args.a)
    mb, cb = cells(args.b)
    same = ("kinds", "eval_seed", "episodes_per_cell")
    if [ma[f] for f in same] != [mb[f] for f in same]:
        raise SystemExit("the two recipes were not judged on the same episodes (kinds, eval seed, episodes differ)")
    rows, tot = [], {"n": 0, "a": 0, "b": 0, "ca": 0, "cb": 0, "a_only": 0, "b_only": 0}
    print(f"| held-out kind | {ma['name']} success / collision | {mb['name']} success / collision | only a / only b |")
    print("|---|---:|---:|---:|")
    for k in ma["kinds"]:
        a, b = ca[k], cb[k]
        sa, sb = [o == "success" for o in a], [o == "success" for o in b]
        ao = sum(x and not y for x, y in zip(sa, sb, strict=True))
        bo = sum(y and not x for x, y in zip(sa, sb, strict=True))
        n = len(a)
        print(f"| {k} | {sum(sa) / n:.2f} / {a.count('collision') / n:.2f} | {sum(sb) / n:.2f} / "
              f"{b.count('collision') / n:.2f} | {ao} / {bo} |")  # fmt: skip
        rows.append({"kind": k, "episodes": n, "a": sum(sa), "b": sum(sb), "a_only": ao, "b_only": bo})
        for key, v in (("n", n), ("a", sum(sa)), ("b", sum(sb)), ("ca", a.count("collision")),
                       ("cb", b.count("collision")), ("a_only", ao), ("b_only", bo)):  # fmt: skip
            tot[key] += v
    n = tot["n"]
    res = {
        "a": ma["name"],
        "b": mb["name"],
        "episodes": n,
        "success_a": round(tot["a"] / n, 4),
        "success_a_ci95": [round(v, 4) for v in wilson_interval(tot["a"], n)],
        "success_b": round(tot["b"] / n, 4),
        "success_b_ci95": [round(v, 4) for v in wilson_interval(tot["b"], n)],
        "collision_a": round(tot["ca"] / n, 4),
        "collision_b": round(tot["cb"] / n, 4),
        "only_a": tot["a_only"],
        "only_b": tot["b_only"],
        "mcnemar_p": mcnemar_p(tot["a_only"], tot["b_only"]),
        "rows": rows,
    }
    print(
        f"pooled unseen {n}: {res['a']} {res['success_a']} {res['success_a_ci95']}, {res['b']} {res['success_b']} "
        f"{res['success_b_ci95']}; discordant {res['only_a']} / {res['only_b']}, McNemar p {res['mcnemar_p']:.3g}"
    )
    print(json.dumps(res))


if __name__ == "__main__":
    main()
