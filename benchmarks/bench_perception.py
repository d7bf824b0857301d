"""Perception benchmark (one command): ``python benchmarks/bench_perception.py [--no-scaling]``.

Prints a table, then one JSON object as the last line. See lidarnav/eval/bench_perception.py.
"""

import sys

from lidarnav.eval.bench_perception import main

if __name__ == "__main__":
    main(scaling="--no-scaling" not in sys.argv)
