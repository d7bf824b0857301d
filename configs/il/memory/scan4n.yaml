# il-cnn with memory + scan points, round 2's model fine-tuned on every tour so far (rounds 1-3 of the scan model)
# with the loss of the samples beside an obstacle (a planar-scan return within 0.6 m of the LiDAR: 20.6 % of
# the training samples) weighted 4x: most held-out failures are collisions in offices, decided in those few steps.
# Data:  the datasets of scan3.yaml (no new collection)
# Train: lidarnav train il --config configs/il/memory/scan4n.yaml
dataset: [out/il_data/expert_s1, out/il_data/mem_dagger_r4, out/il_data/mem_dagger_r4b, out/il_data/scan_dagger_r1, out/il_data/scan_dagger_r2, out/il_data/scan_dagger_r2o, out/il_data/scan_dagger_r3, out/il_data/scan_dagger_r3o]
dataset_split: train
model: {kind: navcnn, size: compact-memory-scan, overrides: {}}
target_source: gt
lr: 0.0002
batch_size: 64
epochs: 3
seed: 0
val_fraction: 0.1
patience: 2
mirror: true
init_from: out/il_data/runs/mem_scan2/best.pt
near_weight: 3.0
near_range: 0.6
checkpoint_dir: out/il_data/runs/mem_scan4n
threads: 2
progress: false
torchscript: true
