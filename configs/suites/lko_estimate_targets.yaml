# The leave-kind-out recipe "estimate_targets" (issue 26; docs/BENCHMARKS.md, "Leave-kind-out") as a suite:
#   lidarnav bench suite configs/suites/lko_estimate_targets.yaml --out out/suite_lko_estimate_targets --workers 2 --json
# The protocol's own stages (collect, train, DAgger rounds, the cells; resumable in the recipe's out folder) and
# its matrix.json; the suite adds one row per judged episode (fold, seen / unseen, test kind) and the report.
name: lko_estimate_targets
evaluation: il-lko
config: ../lko/estimate_targets.yaml
