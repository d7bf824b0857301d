# il-cnn with short-term memory (lidarnav.learning.memory), round 0 = behaviour cloning on expert tours.
# Data:  lidarnav dataset collect --kinds corridor,office,hall --worlds 40 --seed 1 --out out/il_data/expert_s1 --workers 2 --compress
# Train: lidarnav train il --config configs/il/memory/round0.yaml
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
checkpoint_dir: out/il_data/runs/mem_round0
threads: 2
progress: false
torchscript: true
