"""Soak test (issue 23): ``python benchmarks/soak.py --env-episodes 10000 --missions 1000 [--json]``.

Environment episodes and navigator missions in one process; resident memory, open file descriptors and threads
after a warm-up round and after every later round. Prints a table, then one JSON line; exits 1 when resident
memory grew by more than 5 % after the warm-up or descriptors / threads grew. See lidarnav/eval/soak.py.
"""

import sys

from lidarnav.eval.soak import main

if __name__ == "__main__":
    sys.exit(main())
