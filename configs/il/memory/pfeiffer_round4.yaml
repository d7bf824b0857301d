# The baseline (Pfeiffer et al. 2017, paper 000's ref. [17]), compact, on the same data as the memory NavCNN's
# round 4 (expert tours + DAgger rounds 4 / 4b), from scratch, same split, mirror and seed; the shipped
# il-pfeiffer-compact.
# Data:  the expert tours + the two round-4 collections of configs/il/memory/round4.yaml (driven by il-cnn-memory)
# Train: lidarnav train il --config configs/il/memory/pfeiffer_round4.yaml
dataset: [out/il_data/expert_s1, out/il_data/mem_dagger_r4, out/il_data/mem_dagger_r4b]
dataset_split: train
model: {kind: pfeiffer, size: compact, overrides: {}}
target_source: gt
lr: 0.001
batch_size: 64
epochs: 8
seed: 0
val_fraction: 0.1
patience: 3
mirror: true
checkpoint_dir: out/il_data/runs/mem_pfeiffer4
threads: 2
max_train_batches: 3000  # a random 192,000 of the ~239,000 training samples per epoch (~4,000 samples/s here)
progress: false
torchscript: true
