# Paper 000's held-out table as a suite (docs/BENCHMARKS.md, "Paper 000 under real conditions", fresh seed 10):
#   lidarnav bench suite configs/suites/paper000_seed10.yaml --out out/suite_paper000_seed10 --workers 2 --json
# The 300 episodes of `lidarnav eval il --kinds corridor,office,hall --episodes 300 --seed 10` (each in its own
# held-out world), the same drives as that command's, for the shipped model, the paper's baseline and the classic
# navigator (A* + DWA on the map it senses): realism on, scan-matching pose, no collision monitor.
name: paper000_seed10
worlds:
  kinds: [corridor, office, hall]
  eval_seed: 10
  episodes: 300
controllers: [il-cnn-scan, il-pfeiffer-compact, dwa]
faults: [none]
config: {localization: scan_matching}
