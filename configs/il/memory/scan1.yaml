# il-cnn with memory + scan points, DAgger round 1 of the scan model: + tours driven by the scan0 model (beta 0,
# the expert labels every step and takes over only when the learner stalls), 20 worlds of each kind, seed 8.
# Data:  lidarnav dataset collect --kinds corridor,office,hall --worlds 20 --seed 8 --out out/il_data/scan_dagger_r1 --workers 2 --compress --learner out/il_data/runs/mem_scan0/best.pt --beta 0.0
# Train: lidarnav train il --config configs/il/memory/scan1.yaml
dataset: [out/il_data/expert_s1, out/il_data/mem_dagger_r4, out/il_data/mem_dagger_r4b, out/il_data/scan_dagger_r1]
dataset_split: train
model: {kind: navcnn, size: compact-memory-scan, overrides: {}}
target_source: gt
lr: 0.0003
batch_size: 64
epochs: 8
seed: 0
val_fraction: 0.1
patience: 3
mirror: true
init_from: out/il_data/runs/mem_scan0/best.pt
checkpoint_dir: out/il_data/runs/mem_scan1
threads: 2
progress: false
torchscript: true
