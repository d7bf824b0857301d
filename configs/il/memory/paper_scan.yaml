# Paper-size NavCNN (64 filters, target FC 210, FC 1024-1024-512-2: 1,896,714 parameters) on the il-cnn-scan input
# (1080 sweep points + 192 memory points + 360 planar-scan points), from scratch, on the eleven datasets of scan6s.
# The lever left after six compact variants tied (docs/BENCHMARKS.md, session 9): a larger network. Measured at
# batch 64, 2 threads, in one run with the compact model: ~560 samples/s against compact-memory-scan's ~1,600-1,700,
# so one epoch of 564k samples is ~15-17 min here; run it with --resume across sessions. The shipped il-cnn-scan
# (session 10) is best.pt of this run after 7 epochs (best epoch 7, validation MAE 0.0687): it was started with
# epochs: 12 and stopped at a pre-set cutoff after epoch 7 (killed once during epoch 3 and resumed from the epoch-2 checkpoint), so
# epochs is 7 here, the length of the run that made the file.
# Data: the collections listed in configs/il/memory/scan6s.yaml (and the README beside this file).
# Train: lidarnav train il --config configs/il/memory/paper_scan.yaml [--resume]
dataset: [out/il_data/expert_s1, out/il_data/mem_dagger_r4, out/il_data/mem_dagger_r4b, out/il_data/scan_dagger_r1, out/il_data/scan_dagger_r2, out/il_data/scan_dagger_r2o, out/il_data/scan_dagger_r3, out/il_data/scan_dagger_r3o, out/il_data/scan_dagger_s1, out/il_data/scan_dagger_s1o, out/il_data/scan_dagger_s2]
dataset_split: train
model: {kind: navcnn, size: paper, overrides: {memory_points: 192, scan_points: 360}}
target_source: gt
lr: 0.0005
batch_size: 64
epochs: 7
seed: 0
val_fraction: 0.1
patience: 3
mirror: true
checkpoint_dir: out/il_data/runs/paper_scan
threads: 2
progress: false
torchscript: true
