"""Simulator benchmark (one command): ``python benchmarks/bench_sim.py [--quick] [--no-irsim]``.

Prints a table, then one JSON object as the last line. See lidarnav/eval/bench_sim.py.
"""

import sys

from lidarnav.eval.bench_sim import main

if __name__ == "__main__":
    main(quick="--quick" in sys.argv, with_irsim="--no-irsim" not in sys.argv)
