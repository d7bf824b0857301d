# Leave-kind-out (issue 26), recipe "baseline": expert tours only (no DAgger), the compact memory + scan NavCNN,
# five generator kinds. Each fold trains on four kinds and is judged on all five; a bold cell of the matrix is a
# kind the fold never saw. Run (resumable; ~stage by stage):
#   lidarnav eval il-lko --config configs/lko/baseline.yaml --workers 2
name: baseline
out: out/il_lko/baseline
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
eval:
  episodes: 30        # per test kind; world seeds from eval seed 626 (>= 10^9), the same for every fold
  seed: 626
  localization: scan_matching
  realism: true
  classic: true
  reference: {il-cnn-scan: [corridor, office, hall]}   # the shipped model (DAgger, 564k samples) on the same episodes
