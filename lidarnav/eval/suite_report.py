"""The HTML report of a suite (``DIR/report.html``): one self-contained file, inline CSS, pictures as base64 PNG.

Sections: the run (command, settings, backend, time); the controller × fault table (success, collision with
Wilson 95 % intervals, timeout, stopped, goal error, time of the successes); bar charts of success and collision
with the intervals as error bars; one example-trajectory picture per controller (the first world and episode of
the suite, every fault's drive of that same episode drawn over the world's solids, from the trajectories the
records carry); learning curves of the training histories the suite names (``learning_curves``:
``history.json`` of ``lidarnav train il`` or any JSON list of per-epoch rows); the per-cell table; every episode.
"""

from __future__ import annotations

import base64
import html
import io
import json
import math
from pathlib import Path

import numpy as np

__all__ = ["bars_png", "learning_curve_png", "render_html", "trajectory_png", "write_report"]

_CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,"Liberation Sans",sans-serif;margin:24px;color:#1d2733;
background:#fbfcfd}
h1{font-size:24px;margin:0 0 6px}h2{font-size:18px;margin:28px 0 8px;border-bottom:1px solid #d8dee6;
padding-bottom:4px}
table{border-collapse:collapse;font-size:13px;margin:6px 0}th,td{border:1px solid #d8dee6;padding:3px 8px}
th{background:#eef2f6;text-align:left}td{white-space:nowrap}td.n{text-align:right;font-variant-numeric:tabular-nums}
tr:nth-child(even) td{background:#f5f7f9}code{background:#eef2f6;padding:1px 4px;border-radius:3px}
.meta td{border:none;padding:1px 10px 1px 0}.note{background:#fff4d6;border:1px solid #e8cf7a;padding:6px 10px}
.figs{display:flex;flex-wrap:wrap;gap:12px}.figs figure{margin:0}figcaption{font-size:12px;color:#4a5866}
img{max-width:100%;border:1px solid #d8dee6;background:#fff}.ok{color:#1a7f37}.bad{color:#b42318}
"""

_OUTCOME_COLOUR = {"success": "tab:green", "collision": "tab:red", "timeout": "tab:orange", "stopped": "tab:purple"}


def _png(fig) -> bytes:
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    return buf.getvalue()


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def bars_png(per_group: list[dict], controllers: list[str], faults: list[str]) -> bytes:
    """Success and collision rate per fault (groups) and controller (bars), Wilson 95 % intervals as error bars."""
    plt = _plt()
    by = {(g["controller"], g["fault"]): g for g in per_group}
    fig, axes = plt.subplots(1, 2, figsize=(max(7.0, 2.0 + 1.2 * len(faults) * 2), 3.6), squeeze=False)
    width = 0.8 / max(len(controllers), 1)
    x = np.arange(len(faults))
    for ax, key in ((axes[0, 0], "success"), (axes[0, 1], "collision")):
        for i, c in enumerate(controllers):
            vals, lo, hi = [], [], []
            for f in faults:
                g = by.get((c, f))
                p = g[key] if g is not None else math.nan
                ci = g[f"{key}_ci95"] if g is not None else (math.nan, math.nan)
                vals.append(p)
                lo.append(p - ci[0])
                hi.append(ci[1] - p)
            ax.bar(x + (i - (len(controllers) - 1) / 2) * width, vals, width * 0.92, yerr=[lo, hi], capsize=3,
                   label=c, error_kw={"lw": 1})
        ax.set_xticks(x, faults, rotation=20, ha="right", fontsize=8)
        ax.set_ylim(0, 1.05)
        ax.set_ylabel(f"{key} rate")
        ax.set_title(f"{key} (95 % Wilson intervals)", fontsize=10)
        ax.grid(axis="y", alpha=0.3)
    axes[0, 0].legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    return _png(fig)


def _draw_scene(ax, scene) -> None:
    from matplotlib.patches import Circle, Polygon

    for s in scene.solids:
        col = scene.materials[s.material].color
        if s.kind == "circle":
            ax.add_patch(Circle(s.center, s.radius, fc=col, ec="k", lw=0.3, alpha=0.85))
        else:
            ax.add_patch(Polygon(s.vertices, closed=True, fc=col, ec="k", lw=0.3, alpha=0.85))


def trajectory_png(records: list[dict], scene, title: str, success_radius: float = 0.4) -> bytes:
    """The drives of one episode (one record per fault) over the world's solids: start, goal circle (the
    success radius), each trajectory ending in a marker coloured by its outcome. A record without a trajectory
    is drawn as a dashed line from its start to its final pose."""
    plt = _plt()
    from matplotlib.patches import Circle

    fig, ax = plt.subplots(figsize=(5.6, 5.1))
    _draw_scene(ax, scene)
    r0 = records[0]
    sx, sy = r0["start"][0], r0["start"][1]
    gx, gy = r0["goal"][0], r0["goal"][1]
    cmap = plt.get_cmap("tab10")
    for i, r in enumerate(records):
        tr = r.get("trajectory") or []
        fin = r.get("final") or [sx, sy, 0.0]
        col = cmap(i % 10)
        if tr:
            xy = np.asarray(tr, float)
            ax.plot(xy[:, 0], xy[:, 1], "-", color=col, lw=1.8, label=f"{r['fault']}: {r['outcome']}")
        else:
            ax.plot([sx, fin[0]], [sy, fin[1]], "--", color=col, lw=1.2,
                    label=f"{r['fault']}: {r['outcome']} (start → final)")
        marker = "X" if r["outcome"] == "collision" else "o"
        ax.plot(fin[0], fin[1], marker, color=_OUTCOME_COLOUR.get(r["outcome"], "k"), ms=8, mec="k", mew=0.6)
    ax.plot(sx, sy, "s", color="tab:blue", ms=8, mec="k", label="start")
    ax.add_patch(Circle((gx, gy), success_radius, fc="none", ec="tab:green", lw=2))
    ax.plot(gx, gy, "*", color="tab:green", ms=12, mec="k", label="goal")
    xs = [sx, gx] + [p[0] for r in records for p in (r.get("trajectory") or [])]
    ys = [sy, gy] + [p[1] for r in records for p in (r.get("trajectory") or [])]
    b = scene.bounds if hasattr(scene, "bounds") else None
    pad = 2.0
    x0, x1, y0, y1 = min(xs) - pad, max(xs) + pad, min(ys) - pad, max(ys) + pad
    if b is not None:
        try:
            bx0, by0, bx1, by1 = (float(v) for v in b)
            x0, x1, y0, y1 = max(x0, bx0), min(x1, bx1), max(y0, by0), min(y1, by1)
        except (TypeError, ValueError):
            pass
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_xlabel("x m")
    ax.set_ylabel("y m")
    ax.legend(fontsize=7, loc="best")
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    return _png(fig)


_TIMING = ("train_seconds", "samples_per_s", "seconds", "wall_s", "time_s", "lr")


def learning_curve_png(history: list[dict], title: str) -> bytes:
    """Every numeric per-epoch series of a training history (timing columns left out) against the epoch."""
    plt = _plt()
    xkey = next((k for k in ("epoch", "iteration", "round", "step") if history and k in history[0]), None)
    xs = [r.get(xkey, i + 1) for i, r in enumerate(history)] if xkey else list(range(1, len(history) + 1))
    keys = []
    for r in history:
        for k, v in r.items():
            if k != xkey and k not in _TIMING and isinstance(v, int | float) and not isinstance(v, bool) \
                    and k not in keys:
                keys.append(k)
    fig, ax = plt.subplots(figsize=(6.2, 3.6))
    for k in keys:
        ax.plot(xs, [r.get(k, math.nan) for r in history], "-o", ms=3, lw=1.4, label=k)
    from matplotlib.ticker import MaxNLocator

    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel(xkey or "row")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    return _png(fig)


def _img(png: bytes, alt: str) -> str:
    return f'<img alt="{html.escape(alt)}" src="data:image/png;base64,{base64.b64encode(png).decode()}">'


def _ci(d: dict, k: str) -> str:
    lo, hi = d[f"{k}_ci95"]
    return f"{d[k]:.2f} <small>[{lo:.2f}, {hi:.2f}]</small>"


def _num(v, fmt="{:.2f}") -> str:
    return "–" if v is None else fmt.format(v)


def _rates_row(d: dict) -> str:
    return (f'<td class="n">{d["episodes"]}</td><td class="n">{_ci(d, "success")}</td>'
            f'<td class="n">{_ci(d, "collision")}</td><td class="n">{d["timeout"]:.2f}</td>'
            f'<td class="n">{d["stopped"]:.2f}</td><td class="n">{_num(d["mean_goal_error_m"])}</td>'
            f'<td class="n">{_num(d["mean_time_success_s"], "{:.1f}")}</td>'
            f'<td class="n">{_num(d["mean_collision_speed_mps"])}</td>')


_RATE_HEAD = ("<th>episodes</th><th>success [95 % CI]</th><th>collision [95 % CI]</th><th>timeout</th>"
              "<th>stopped</th><th>goal error m</th><th>time (succ.) s</th><th>collision speed m/s</th>")


def _example_figures(suite, records: list[dict]) -> list[tuple[str, bytes]]:
    """(caption, PNG) per controller: the suite's first world and episode, every fault's drive of it."""
    from lidarnav.eval.suite import suite_scene

    if not records or "start" not in records[0]:  # an evaluation whose records carry no start (3dmrm)
        return []
    if getattr(suite, "evaluation", "suite") == "rl":  # pool worlds of several kinds, drawn per episode: no picture
        return []
    first = records[0]
    kind, ws, ep = first["kind"], int(first["world_seed"]), int(first["episode"])
    scene = suite_scene(suite, kind, ws)
    radius = float(suite.config.get("success_radius", 0.4))
    out = []
    for c in suite.controllers:
        recs = [r for r in records if r["controller"] == c.name and r["kind"] == kind
                and int(r["world_seed"]) == ws and int(r["episode"]) == ep]
        if not recs:
            continue
        cap = f"{c.name}: world {kind} seed {ws}, episode {ep}, {len(recs)} fault(s)"
        out.append((cap, trajectory_png(recs, scene, cap, radius)))
    return out


def _worlds_text(suite) -> str:
    e = html.escape
    if getattr(suite, "evaluation", "suite") == "faults":
        return (f"{e(', '.join(suite.kinds))}: the episodes of <code>lidarnav eval faults</code>, seed {suite.seed}, "
                f"{suite.episodes_per_cell} per cell (one world each, the same in every cell)")
    if getattr(suite, "evaluation", "suite") == "rl":
        return (f"{suite.episodes_per_cell} random start/goal episodes in {suite.config.get('pool')} unseen worlds "
                f"(evaluation seed {suite.seed}{', kinds ' + e(', '.join(suite.kinds)) if suite.kinds else ''}), "
                f"the episodes of <code>lidarnav eval rl</code>")
    if getattr(suite, "evaluation", "suite") == "3dmrm":
        c = suite.config
        return (f"{e(', '.join(suite.kinds))}: {suite.episodes_per_cell} unseen worlds per kind (evaluation seed "
                f"{suite.seed}), the missions of <code>lidarnav eval 3dmrm</code>; localisation "
                f"{e(c.get('localization', ''))}{', pan-tilt frames in the 3D map' if c.get('pantilt_map') else ''}"
                f"{', planar map only' if c.get('planar') else ''}")
    if getattr(suite, "evaluation", "suite") == "il-lko":
        return (f"{e(', '.join(suite.kinds))}: the leave-kind-out recipe <code>{e(suite.config.get('recipe', ''))}"
                f"</code> ({e(suite.config.get('lko', ''))}), {suite.episodes_per_cell} episodes per test kind, "
                f"evaluation seed {suite.seed}; <code>lidarnav eval il-lko</code>")
    if getattr(suite, "evaluation", "suite") == "fusion-laps":
        return (f"{suite.episodes_per_cell} laps of unseen corridor_loop test floors (seed {suite.seed}), the laps of "
                f"<code>lidarnav eval fusion-laps</code>")
    if getattr(suite, "evaluation", "suite") == "obstacles":
        return (f"the episodes of <code>lidarnav eval obstacles</code>: world seeds {suite.seed} .. "
                f"{suite.seed + suite.episodes_per_cell - 1} ({e(', '.join(suite.faults))}), the crawler")
    if getattr(suite, "evaluation", "suite") == "barn":
        return (f"{len(suite.seeds)} BARN worlds ({e(str(suite.config.get('worlds')))}) × {suite.episodes_per_cell} "
                f"trial(s), the rules of <code>lidarnav eval barn</code> (seed {suite.seed})")
    if getattr(suite, "eval_seed", None) is not None:
        return (f"{e(', '.join(suite.kinds))}: the {suite.eval_episodes} episodes of <code>lidarnav eval il</code> "
                f"seed {suite.eval_seed} (one world each)")
    return ((f"{e(', '.join(suite.kinds))} × seeds {e(', '.join(map(str, suite.seeds)))}" if suite.kinds else "")
            + (f"{'; ' if suite.kinds else ''}files {e(', '.join(Path(f).name for f in suite.files))}"
               if suite.files else "")
            + f", {suite.episodes_per_cell} episode(s) per world (start/goal seed {suite.episode_seed})")


def render_html(suite, records: list[dict], summary: dict, result: dict) -> str:
    """The report's HTML text."""
    e = html.escape
    ctrls = [c.name for c in suite.controllers]
    faults = list(suite.faults)
    parts = [f"<!DOCTYPE html><html lang=\"en\"><head><meta charset=\"utf-8\"><title>lidarnav suite "
             f"{e(suite.name)}</title><style>{_CSS}</style></head><body>",
             f"<h1>Suite <code>{e(suite.name)}</code></h1>"]
    meta = [
        ("command", f"<code>{e(result.get('command') or '')}</code>"),
        ("suite file", e(suite.source or "–")),
        ("episodes", f"{result['rows']} in {result['cells']} cells ({result['ran']} run, {result['resumed']} "
                     f"resumed)"),
        ("worlds", _worlds_text(suite)),
        ("controllers", e(", ".join(ctrls))),
        ("faults", e(", ".join(faults))),
        ("collision monitor", "on" if suite.safety else "off"),
        ("configuration", f"<code>{e(json.dumps(suite.config, sort_keys=True))}</code>"),
        ("backend", f"{e(str(result['backend']))}, {result['workers']} worker(s); {result['wall_s']:.1f} s wall, "
                    f"{result['episode_wall_s']:.1f} s in episodes"),
    ]
    parts.append('<table class="meta">' + "".join(f"<tr><td><b>{k}</b></td><td>{v}</td></tr>" for k, v in meta)
                 + "</table>")
    if result.get("note"):
        parts.append(f'<p class="note">{e(result["note"])}</p>')
    if result.get("not_applicable"):
        na = ", ".join(f"{d['controller']} × {d['fault']}" for d in result["not_applicable"])
        parts.append(f'<p class="note">Not applicable (the fault touches nothing in the loop), not run: {e(na)}</p>')
    parts.append("<h2>Controller × fault</h2><table><tr><th>controller</th><th>fault</th>" + _RATE_HEAD + "</tr>")
    for g in summary["per_group"]:
        parts.append(f"<tr><td>{e(g['controller'])}</td><td>{e(g['fault'])}</td>{_rates_row(g)}</tr>")
    parts.append("</table>")
    if summary["per_group"]:
        run_faults = [f for f in faults if any(g["fault"] == f for g in summary["per_group"])]
        parts.append("<h2>Success and collision</h2>"
                     + _img(bars_png(summary["per_group"], ctrls, run_faults), "success and collision bars"))
    figs = _example_figures(suite, records)
    if figs:
        parts.append("<h2>Example trajectories</h2><div class=\"figs\">")
        for cap, png in figs:
            parts.append(f"<figure>{_img(png, cap)}<figcaption>{e(cap)}</figcaption></figure>")
        parts.append("</div>")
    if suite.learning_curves:
        parts.append("<h2>Learning curves</h2><div class=\"figs\">")
        for p in suite.learning_curves:
            try:
                hist = json.loads(Path(p).read_text())
                if isinstance(hist, dict):  # {"history": [...]} (a summary) or {"rows": [...]}
                    hist = hist.get("history") or hist.get("rows") or []
                png = learning_curve_png(list(hist), str(p))
                parts.append(f"<figure>{_img(png, str(p))}<figcaption>{e(str(p))} ({len(hist)} rows)"
                             f"</figcaption></figure>")
            except (OSError, ValueError, TypeError, AttributeError) as err:
                parts.append(f'<p class="note">{e(str(p))}: not a training history ({e(str(err))})</p>')
        parts.append("</div>")
    parts.append("<h2>Cells (world × controller × fault)</h2><table><tr><th>world</th><th>seed</th>"
                 "<th>controller</th><th>fault</th>" + _RATE_HEAD + "</tr>")
    for c in summary["per_cell"]:
        seed = "–" if c["world_seed"] is None else c["world_seed"]
        parts.append(f"<tr><td>{e(c['kind'])}</td><td class=\"n\">{seed}</td><td>{e(c['controller'])}"
                     f"</td><td>{e(c['fault'])}</td>{_rates_row(c)}</tr>")
    parts.append("</table>")
    limit = 2000
    parts.append(f"<h2>Episodes</h2><details><summary>{len(records)} episode records"
                 f"{f' (first {limit})' if len(records) > limit else ''}</summary><table><tr><th>task</th>"
                 "<th>outcome</th><th>reason</th><th>time s</th><th>path m</th><th>straight m</th>"
                 "<th>goal error m</th><th>wall s</th></tr>")
    for r in records[:limit]:
        cls = "ok" if r["outcome"] == "success" else "bad"
        parts.append(f"<tr><td>{e(r['task'])}</td><td class=\"{cls}\">{e(r['outcome'])}</td><td>{e(r['reason'])}"
                     f"</td><td class=\"n\">{r['time_s']:.1f}</td><td class=\"n\">{r['path_length_m']:.2f}</td>"
                     f"<td class=\"n\">{r['distance_m']:.2f}</td><td class=\"n\">{r['goal_error_m']:.2f}</td>"
                     f"<td class=\"n\">{r.get('wall_s', math.nan):.1f}</td></tr>")
    parts.append("</table></details>")
    parts.append(f"<p><small>results: <code>{e(result['results'])}</code> (one row per episode; polars or DuckDB: "
                 f"<code>SELECT controller, fault, avg(success::INT) FROM '{e(result['results'])}' GROUP BY ALL"
                 f"</code>)</small></p></body></html>")
    return "\n".join(parts)


def write_report(path, suite, records: list[dict], summary: dict, result: dict) -> Path:
    from lidarnav.fileio import atomic_write_text

    return atomic_write_text(path, render_html(suite, records, summary, result))
