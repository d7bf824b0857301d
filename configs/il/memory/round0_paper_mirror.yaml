# Augmentation comparison (issue 6): round 0 of the memory model with paper 000's label-keeping mirror
# Data:  lidarnav dataset collect --kinds corridor,office,hall --worlds 40 --seed 1 --out out/il_data/expert_s1 --workers 2 --compress
# Train: lidarnav train il --config configs/il/memory/round0_paper_mirror.yaml
# Result (2026-12-20, 150 episodes, seed 0): 0.680 vs 0.580 for round0.yaml (consistent mirror); docs/BENCHMARKS.md
dataset: [out/il_data/expert_s1]
dataset_split: train
model: {kind: navcnn, size: compact-memory, overrides: {}}
target_source: gt
lr: 0.001
batch_size: 64
epochs: 12
seed: 0
val_fraction: 0.1
patience: 3
mirror: true
mirror_labels: paper  # the scene is mirrored, C_d and omega kept (round0.yaml: consistent)
checkpoint_dir: out/il_data/runs/mem_round0_paper_mirror
threads: 2  # session 4 ran it with 1 thread beside the DAgger chain (stopped after 3 epochs); session 5 ran it whole with 2
progress: false
torchscript: true
