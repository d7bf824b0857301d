"""``lidarnav slam g2o``: optimise a g2o pose graph with GTSAM and report χ² before/after.

The front end's ``cli_slam.py`` calls :func:`register` on its ``slam`` sub-app.

Examples::

    lidarnav slam g2o ../shared/data/posegraph_g2o/intel.g2o -o intel_opt.g2o
    lidarnav slam g2o ../shared/data/posegraph_g2o/manhattan.g2o --iterations 50 --json
"""

from __future__ import annotations

import json
from pathlib import Path

import typer


def register(slam_app: typer.Typer) -> None:
    """Add the ``g2o`` command to ``slam_app``."""

    @slam_app.command("g2o")
    def g2o_cmd(
        file: Path = typer.Argument(..., help="g2o file (2D VERTEX_SE2/EDGE_SE2 or 3D VERTEX_SE3:QUAT/EDGE_SE3:QUAT)"),
        output: Path | None = typer.Option(None, "-o", "--output", help="write the optimised 2D graph here"),
        iterations: int = typer.Option(100, "--iterations", help="maximum optimiser iterations"),
        method: str = typer.Option("lm", "--method", help="lm (Levenberg-Marquardt) or gn (Gauss-Newton)"),
        as_json: bool = typer.Option(False, "--json", help="print one JSON object as the last line"),
    ) -> None:
        """Optimise a pose graph with GTSAM; print χ² (Σ eᵀΩe) before and after and the time taken."""
        import time

        from lidarnav.errors import LidarnavError
        from lidarnav.io.g2o import G2OGraph2D, optimize_g2o, read_g2o, write_g2o

        try:
            t0 = time.perf_counter()
            graph = read_g2o(file)
            t_read = time.perf_counter() - t0
            opt, rep = optimize_g2o(graph, iterations=iterations, method=method)
            if output is not None:
                if not isinstance(opt, G2OGraph2D):
                    raise LidarnavError(f"{file}: writing is supported for 2D graphs only")
                write_g2o(output, opt)
        except LidarnavError as e:
            typer.secho(f"error: {e}", fg="red", err=True)
            raise typer.Exit(2) from None
        out = {
            "file": str(file),
            "dimension": 2 if isinstance(graph, G2OGraph2D) else 3,
            "vertices": rep.vertices,
            "edges": rep.edges,
            "initial_guess": "file" if getattr(graph, "had_vertices", True) else "spanning tree of edges",
            "chi2_before": rep.chi2_before,
            "chi2_after": rep.chi2_after,
            "iterations": rep.iterations,
            "method": rep.method,
            "read_s": round(t_read, 4),
            "optimise_s": round(rep.time_s, 4),
            "output": str(output) if output is not None else None,
        }
        typer.echo(f"{file.name}: {rep.vertices} vertices, {rep.edges} edges ({out['initial_guess']})")
        typer.echo(f"chi2 before {rep.chi2_before:.6g}  after {rep.chi2_after:.6g}  "
                   f"({rep.iterations} {method} iterations, {rep.time_s:.2f} s; read {t_read:.2f} s)")
        if output is not None:
            typer.echo(f"wrote {output}")
        if as_json:
            typer.echo(json.dumps(out))
