# Leave-kind-out (issue 26), recipe "dagger": the baseline (same collect and train sections, so its expert-only
# fold models are reused) plus one DAgger round per fold in 6 fresh training worlds of each of the fold's own
# kinds, fine-tuned 3 epochs on expert + DAgger tours. Judged on the unseen cells (the recipe comparison).
#   lidarnav eval il-lko --config configs/lko/dagger.yaml --workers 2
name: dagger
out: out/il_lko/dagger
kinds: [corridor, office, hall, warehouse, cluttered]
folds: leave_one_out
include_all: false   # the fold "all" (every kind) is for the recipe that is chosen: it then ships
collect:
  worlds: 12          # per kind: training world seeds 21*10^6 + i
  seed: 21
  compress: true
  expert: {}
train:
  model: {kind: navcnn, size: compact-memory-scan, overrides: {}}
  target_source: gt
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
