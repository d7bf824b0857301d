# Paper 000's navigation control CNN at the paper's size (~1.9 M parameters), trained as in §III.B:
# MAE loss (eq. 3), Adam. The paper (Keras, one RTX 2080 Ti) gives no learning rate, batch or epoch count:
# these are Keras' Adam default and a common batch; on this project's 2-core CPU one epoch of 125k samples
# takes ~7 min at ~300 samples/s.
# Run: lidarnav train il --config configs/il/paper.yaml      (or python -m lidarnav.learning.train_il ...)
dataset: out/datasets/il          # folder written by `lidarnav dataset collect` (manifest.json + shards)
dataset_split: train              # train-split tours only; validation is split off BY EPISODE below
model:
  kind: navcnn
  size: paper                     # 64 filters, target FC 210, FC 1024-1024-512-2
  overrides: {}                   # e.g. {target_width: 30} for the Fig. 8 ablation
target_source: gt                 # C_d from ground-truth poses (odom: from the drifting wheel odometry)
optimiser: adam
lr: 0.001
weight_decay: 0.0
batch_size: 64
epochs: 40
seed: 0
val_fraction: 0.2                 # paper: 200k train / 50k test
patience: 5                       # early stopping
min_delta: 0.0001
checkpoint_dir: out/il/paper
threads: 2
max_train_batches: null
progress: true
torchscript: true
