# Leave-kind-out (issue 26), recipe "estimate_targets": the dagger recipe with the relative target from the
# robot's own estimate in training, as in evaluation — the expert tours and the DAgger rounds record the
# scan-matching estimate (wheel odometry + PL-ICP on the VLP-16 ring: lidarnav/learning/estimate.py) as
# target_odom, the DAgger learner drives on it, and the network trains on it (target_source: odom).
# Judged on the unseen cells, paired with the dagger recipe.
#   lidarnav eval il-lko --config configs/lko/estimate_targets.yaml --workers 2
name: estimate_targets
out: out/il_lko/estimate_targets
kinds: [corridor, office, hall, warehouse, cluttered]
folds: leave_one_out
include_all: false   # the fold "all" (every kind) is for the recipe that is chosen: it then ships
collect:
  worlds: 12          # per kind: training world seeds 21*10^6 + i
  seed: 21
  compress: true
  expert: {pose_estimate: scan_matching}
train:
  model: {kind: navcnn, size: compact-memory-scan, overrides: {}}
  target_source: odom
  lr: 0.001
  batch_size: 64
  epochs: 6
  patience: 2
  val_fraction: 0.1
  mirror: true
  seed: 0
  threads: 2
  torchscript: false
dagger:
  rounds: 1
  worlds: 6           # per training kind and round: world seeds (23 + r - 1)*10^6 + i, never a held-out kind
  seed: 23
  epochs: 3
  config: {beta: 0.0} # the learner drives every step (the expert takes over only at stalls / low clearance)
eval:
  episodes: 30        # per test kind; world seeds from eval seed 626 (>= 10^9), the same for every fold
  seed: 626
  localization: scan_matching
  realism: true
  classic: true
  cells: unseen
  reference: {il-cnn-scan: [corridor, office, hall]}   # the shipped model (DAgger, 564k samples) on the same episodes
