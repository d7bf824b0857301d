# il-cnn with memory + scan points: scan3 (round 3, lr 2e-4) continued at a quarter of the learning rate on the
# same eight datasets — a step decay of Adam's rate, which the constant-rate rounds never had.
# Data:  the datasets of scan3.yaml (no new collection)
# Train: lidarnav train il --config configs/il/memory/scan5a.yaml
dataset: [out/il_data/expert_s1, out/il_data/mem_dagger_r4, out/il_data/mem_dagger_r4b, out/il_data/scan_dagger_r1, out/il_data/scan_dagger_r2, out/il_data/scan_dagger_r2o, out/il_data/scan_dagger_r3, out/il_data/scan_dagger_r3o]
dataset_split: train
model: {kind: navcnn, size: compact-memory-scan, overrides: {}}
target_source: gt
lr: 0.00005
batch_size: 64
epochs: 2
seed: 0
val_fraction: 0.1
patience: 1
mirror: true
init_from: out/il_data/runs/mem_scan3/best.pt
checkpoint_dir: out/il_data/runs/mem_scan5a
threads: 2
progress: false
torchscript: true
