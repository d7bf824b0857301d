# Leave-kind-out (issue 26), recipe "mount_jitter": the baseline with the VLP-16 height drawn per tour (±5 cm), the compact memory + scan NavCNN,
# five generator kinds. Each fold trains on four kinds and is judged on all five; a bold cell of the matrix is a
# kind the fold never saw. Run (resumable; ~stage by stage):
#   lidarnav eval il-lko --config configs/lko/mount_jitter.yaml --workers 2
name: mount_jitter
out: out/il_lko/mount_jitter
kinds: [corridor, office, hall, warehouse, cluttered]
folds: leave_one_out
include_all: false   # recipe comparison; the chosen recipe reruns with true for the shipped model
collect:
  worlds: 12          # per kind: training world seeds 21*10^6 + i
  seed: 21
  compress: true
  expert: {mount_height_jitter: 0.05}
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
  cells: unseen       # a recipe is chosen on the unseen cells; the seen ones are in the baseline's full matrix
  reference: {il-cnn-scan: [corridor, office, hall]}   # the shipped model (DAgger, 564k samples) on the same episodes
