# Control for il-cnn-scan (configs/il/memory/scan1.yaml): the same fine-tuning — same four datasets, split, seed,
# learning rate, epochs — of the memory model WITHOUT the scan block, started from round 4 (the memory model
# fine-tuned on the first three datasets, as scan0 is for the scan model). Separates the scan block's effect from
# that of the extra on-policy data (scan_dagger_r1 was driven by the scan0 model).
# Train: lidarnav train il --config configs/il/memory/noscan_control.yaml   (needs out/il_data/runs/mem_round4/best.pt)
# The session's run was stopped after epoch 3 for time (scan1's best weights are its epoch 3 too); its best.pt
# (epoch 3) is what docs/BENCHMARKS.md reports.
dataset: [out/il_data/expert_s1, out/il_data/mem_dagger_r4, out/il_data/mem_dagger_r4b, out/il_data/scan_dagger_r1]
dataset_split: train
model: {kind: navcnn, size: compact-memory, overrides: {}}
target_source: gt
lr: 0.0003
batch_size: 64
epochs: 8
seed: 0
val_fraction: 0.1
patience: 3
mirror: true
init_from: out/il_data/runs/mem_round4/best.pt
checkpoint_dir: out/il_data/runs/mem_noscan_control
threads: 2
progress: false
torchscript: true
