# The leave-kind-out recipe "baseline" (issue 26; docs/BENCHMARKS.md, "Leave-kind-out") as a suite:
#   lidarnav bench suite configs/suites/lko_baseline.yaml --out out/suite_lko_baseline --workers 2 --json
# The protocol's own stages (collect, train, DAgger rounds, the cells; resumable in the recipe's out folder) and
# its matrix.json; the suite adds one row per judged episode (fold, seen / unseen, test kind) and the report.
name: lko_baseline
evaluation: il-lko
config: ../lko/baseline.yaml
