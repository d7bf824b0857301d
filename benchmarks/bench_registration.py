"""3D odometry benchmark (one command): ``python benchmarks/bench_registration.py [--json [PATH]] [--tuning]``.

Ours (numba voxel-hash odometry, point to plane on planar voxels) against KISS-ICP and small_gicp on the KITTI
frames and on simulated VLP-16 sequences with ground truth, in one process, every method single-threaded. Prints
a table, then one JSON object as the last line. See lidarnav/eval/bench_registration.py.
"""

import os
import sys
from pathlib import Path

for _v in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")  # one thread for every method, before numpy / numba load

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from lidarnav.eval.bench_registration import main  # noqa: E402

if __name__ == "__main__":
    main()
