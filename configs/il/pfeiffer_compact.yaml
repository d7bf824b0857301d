# The compact baseline (~0.18 M parameters), same training as configs/il/compact.yaml: `il-pfeiffer-compact`.
dataset: out/datasets/il
dataset_split: train
model:
  kind: pfeiffer
  size: compact
target_source: gt
lr: 0.001
batch_size: 64
epochs: 20
seed: 0
val_fraction: 0.2
patience: 4
checkpoint_dir: out/il/pfeiffer_compact
threads: 2
