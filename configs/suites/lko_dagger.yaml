# The leave-kind-out recipe "dagger" (issue 26; docs/BENCHMARKS.md, "Leave-kind-out") as a suite:
#   lidarnav bench suite configs/suites/lko_dagger.yaml --out out/suite_lko_dagger --workers 2 --json
# The protocol's own stages (collect, train, DAgger rounds, the cells; resumable in the recipe's out folder) and
# its matrix.json; the suite adds one row per judged episode (fold, seen / unseen, test kind) and the report.
name: lko_dagger
evaluation: il-lko
config: ../lko/dagger.yaml
