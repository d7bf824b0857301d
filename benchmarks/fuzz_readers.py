"""Issue 23, "Bad input, fuzzed": run every reader fuzz target of ``tests/fuzz`` long and summarise.

``python benchmarks/fuzz_readers.py`` runs each ``test_fuzz_*`` target of ``tests/fuzz`` with 10,000 generated inputs
(``--examples``), one target at a time in its own pytest process (``-p no:xdist``), and prints one JSON object: per
target the inputs run, what came out (``ok`` or the LidarnavError subclass), the wall time, and whether it failed
(a failure is a bug: another exception type, an error without the file, a hang past the per-input limit, a memory
jump); ``--out`` also writes it to a file. ``--targets pcd ply`` picks targets by substring.
The same targets run in the normal test suite at a small count; ``LIDARNAV_FUZZ_EXAMPLES=N pytest tests/fuzz`` is the
hand-made equivalent of this script.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FUZZ = ROOT / "tests" / "fuzz"


def collect() -> list[str]:
    out = subprocess.run(
        [sys.executable, "-m", "pytest", str(FUZZ), "--collect-only", "-o", "addopts=", "-q", "-p",
         "no:cacheprovider", "-p", "no:xdist"],
        capture_output=True, text=True, cwd=ROOT, check=False,
    ).stdout
    return [line.strip() for line in out.splitlines() if "::test_fuzz_" in line]


def run_target(node: str, examples: int, timeout: float) -> dict:
    with tempfile.TemporaryDirectory(prefix="fuzz_") as tmp:
        rep = Path(tmp) / "report.json"
        env = {**os.environ, "LIDARNAV_FUZZ_EXAMPLES": str(examples), "LIDARNAV_FUZZ_REPORT": str(rep)}
        t0 = time.perf_counter()
        try:
            p = subprocess.run(
                [sys.executable, "-m", "pytest", node, "-q", "-p", "no:cacheprovider", "-p", "no:xdist", "-x"],
                capture_output=True, text=True, cwd=ROOT, env=env, timeout=timeout, check=False,
            )
            rc, tail = p.returncode, (p.stdout + p.stderr)[-3000:]
        except subprocess.TimeoutExpired:
            rc, tail = -1, f"timed out after {timeout} s"
        wall = time.perf_counter() - t0
        counts = json.loads(rep.read_text()) if rep.is_file() else {}
    res = {
        "node": node,
        "passed": rc == 0,
        "wall_s": round(wall, 1),
        "inputs": sum(c["inputs"] for c in counts.values()),
        "outcomes": {t: c["outcomes"] for t, c in counts.items()},
    }
    if rc != 0:
        res["failure"] = tail
    return res


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--examples", type=int, default=10_000, help="generated inputs per target")
    ap.add_argument("--targets", nargs="*", default=None, help="substrings of the targets to run (default: all)")
    ap.add_argument("--timeout", type=float, default=3600.0, help="s per target")
    ap.add_argument("--out", type=Path, default=None, help="also write the JSON summary here")
    args = ap.parse_args(argv)
    nodes = collect()
    if args.targets:
        nodes = [n for n in nodes if any(t in n for t in args.targets)]
    results = []
    for node in nodes:
        r = run_target(node, args.examples, args.timeout)
        print(f"{node}: {r['inputs']} inputs, {'ok' if r['passed'] else 'FAILED'}, {r['wall_s']} s", file=sys.stderr)
        results.append(r)
    summary = {
        "examples_per_target": args.examples,
        "targets": len(results),
        "inputs": sum(r["inputs"] for r in results),
        "failed": [r["node"] for r in results if not r["passed"]],
        "results": results,
    }
    text = json.dumps(summary, indent=1)
    if args.out:
        args.out.write_text(text + "\n")
    print(text)
    return summary


if __name__ == "__main__":
    sys.exit(1 if main()["failed"] else 0)
