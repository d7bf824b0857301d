# The compact navigation control CNN (~0.17 M parameters: 32 filters, FC 256-256-128-2, target FC 210): the
# model shipped as `il-cnn-compact`, sized to train in <= 30 minutes on this project's 2-core CPU.
# Run: lidarnav train il --config configs/il/compact.yaml      (or python -m lidarnav.learning.train_il ...)
dataset: out/datasets/il
dataset_split: train
model:
  kind: navcnn
  size: compact
  overrides: {}
target_source: gt
optimiser: adam
lr: 0.001
weight_decay: 0.0
batch_size: 64
epochs: 20
seed: 0
val_fraction: 0.2
patience: 4
min_delta: 0.0001
checkpoint_dir: out/il/compact
threads: 2
max_train_batches: null
progress: true
torchscript: true
