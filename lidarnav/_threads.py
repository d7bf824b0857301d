"""Numba's threading layer for the whole package, chosen before the first parallel kernel runs.

The default (``omp``, GNU OpenMP here) keeps its worker threads spinning after every parallel kernel — the
sensors' raycasts run one at every simulation step — and a torch call that follows in the same process then
competes with them: a network forward that takes 0.4 ms alone took 56 ms right after a VLP-16 raycast, and the
learned controllers' step inside an evaluation episode 20–38 ms instead of 5–7 ms (measured 2026-12-21 on the
2-core machine; docs/BENCHMARKS.md). Numba's own ``workqueue`` layer has no such wait and is fork-safe; unlike
``omp`` it is not thread-safe (two Python threads must not launch parallel kernels at the same time, which
nothing in lidarnav does — its threaded k-NN kernels are serial ones). A ``NUMBA_THREADING_LAYER`` set by the
user is left alone.
"""

from __future__ import annotations

import os
import sys

LAYER = "workqueue"


def choose_threading_layer() -> str:
    """Select ``LAYER`` unless the user has chosen one; returns the layer in force (for numba imported later
    and for child processes through the environment, for a numba imported earlier through its config)."""
    chosen = os.environ.setdefault("NUMBA_THREADING_LAYER", LAYER)
    nb = sys.modules.get("numba")
    if nb is not None and chosen == LAYER:
        nb.config.THREADING_LAYER = LAYER
    return chosen
