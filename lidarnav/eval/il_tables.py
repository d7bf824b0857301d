"""Paper 000's result tables (§V, Tables 2–6) from :func:`lidarnav.eval.il_eval.paper_protocol` records.

Tables 2–5: the five experiments of one unseen environment (UE1 … UE4) — desired target position, final robot
position, error distance, navigation distance, succeeded / failed, and the average success rate; a failed
experiment shows ``X`` in the position, error and distance columns, as the paper does. Table 6: all twenty
experiments of one controller in one table with an ``Unseen Environment`` column and the overall success rate
(the paper prints it for its baseline, ref. [17]: run ``--controller il-pfeiffer`` for that).

Positions are in the frame of the robot's start pose (x forward, y left, metres), as the paper's targets are given
relative to where the robot was placed.
"""

from __future__ import annotations

import math

__all__ = ["ORDINALS", "format_table", "paper_tables", "start_frame"]

ORDINALS = ("1st", "2nd", "3rd", "4th", "5th", "6th", "7th", "8th", "9th", "10th")


def start_frame(start, xy) -> tuple[float, float]:
    """World point ``xy`` in the frame of the start pose (x, y, θ)."""
    c, s = math.cos(start[2]), math.sin(start[2])
    dx, dy = xy[0] - start[0], xy[1] - start[1]
    return (c * dx + s * dy, -s * dx + c * dy)


def _pos(p) -> str:
    return f"({p[0]:.4f},{p[1]:.4f})"


def _row(rec: dict) -> list[str]:
    target = start_frame(rec["start"], rec["goal"])
    t = f"({target[0]:.1f},{target[1]:.1f})"
    if not rec["success"]:
        return [t, "X", "X", "X", f"Failed ({rec['outcome']})"]
    final = start_frame(rec["start"], rec["final"])
    return [t, _pos(final), f"{rec['goal_error_m']:.2f} m", f"{rec['path_length_m']:.4f} m", "Succeeded"]


def format_table(title: str, header: list[str], rows: list[list[str]], footer: tuple[str, str]) -> str:
    """Tab-free fixed-width text table with a title line and a final ``footer`` (label, value) row."""
    widths = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(header)]
    line = "  ".join("-" * w for w in widths)
    out = [title, line, "  ".join(h.ljust(w) for h, w in zip(header, widths, strict=True)), line]
    out += ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)) for r in rows]
    out.append(line)
    label, value = footer
    pad = sum(widths) + 2 * (len(widths) - 1) - len(label) - len(value)
    out.append(label + " " * max(2, pad) + value)
    return "\n".join(out)


def _rate(recs: list[dict]) -> str:
    return f"{100.0 * sum(r['success'] for r in recs) / max(len(recs), 1):.0f}%"


def paper_tables(records: list[dict], controller: str = "il-cnn") -> str:
    """Tables 2–5 (one per environment) and the Table 6 layout (all environments) as one text block."""
    names = list(dict.fromkeys(r["name"] for r in records))
    blocks = []
    for k, name in enumerate(names):
        recs = [r for r in records if r["name"] == name]
        rows = [[ORDINALS[i] if i < len(ORDINALS) else f"{i + 1}th", *_row(r)] for i, r in enumerate(recs)]
        header = [f"Experiments in {name}", "Desired Target Position", "Final Robot Position", "Error Distance",
                  "Navigation Distance", "Succeeded/Failed"]
        title = (f"TABLE {k + 2}. Experimental results of the {len(recs)} experiments of the robot mapless "
                 f"navigation in the {name} ({controller}).")
        blocks.append(format_table(title, header, rows, ("Average Success Rate", _rate(recs))))
    rows = []
    for name in names:
        recs = [r for r in records if r["name"] == name]
        for i, r in enumerate(recs):
            rows.append([name if i == 0 else "", ORDINALS[i] if i < len(ORDINALS) else f"{i + 1}th", *_row(r)])
    header = ["Unseen Environment", "Experiments", "Desired Target Position", "Final Robot Position",
              "Error Distance", "Navigation Distance", "Succeeded/Failed"]
    title = (f"TABLE {len(names) + 2}. Experimental results of {controller} for the {len(names)} unseen "
             f"environments (the layout of the paper's Table 6).")
    blocks.append(format_table(title, header, rows, ("Average Success Rate", _rate(records))))
    return "\n\n".join(blocks)
