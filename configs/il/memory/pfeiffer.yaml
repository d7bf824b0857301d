# The baseline (Pfeiffer et al. 2017, paper 000's ref. [17]), compact, trained on the same data as the round-3 memory
# NavCNN (expert tours + all three DAgger rounds), from scratch, same split, mirror and seed.
# Train: lidarnav train il --config configs/il/memory/pfeiffer.yaml
dataset: [out/il_data/expert_s1, out/il_data/mem_dagger_r1, out/il_data/mem_dagger_r2, out/il_data/mem_dagger_r3]
dataset_split: train
model: {kind: pfeiffer, size: compact, overrides: {}}
target_source: gt
lr: 0.001
batch_size: 64
epochs: 3
seed: 0
val_fraction: 0.1
patience: 3
mirror: true
checkpoint_dir: out/il_data/runs/mem_pfeiffer
threads: 2
max_train_batches: 2000  # a random 128,000 training samples per epoch: the scan CNN trains at ~600 samples/s here
progress: false
torchscript: true
