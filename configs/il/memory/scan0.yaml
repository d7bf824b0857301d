# il-cnn with memory + scan points (lidarnav.learning.scan_points): the shipped il-cnn-memory's weights (DAgger round 3)
# fine-tuned with the planar scan appended as 360 bearing-ordered points (1080 + 192 + 360 = 1632 input points), on
# the expert tours + the two round-4 collections (driven by il-cnn-memory). The weights fit unchanged: the average
# pool makes the signal CNN length-free.
# Data:  the expert tours + out/il_data/mem_dagger_r4, out/il_data/mem_dagger_r4b (configs/il/memory/round4.yaml)
# Train: lidarnav train il --config configs/il/memory/scan0.yaml   (needs out/il_data/runs/mem_round3/best.pt: the shipped il-cnn-memory.pt)
dataset: [out/il_data/expert_s1, out/il_data/mem_dagger_r4, out/il_data/mem_dagger_r4b]
dataset_split: train
model: {kind: navcnn, size: compact-memory-scan, overrides: {}}
target_source: gt
lr: 0.0005
batch_size: 64
epochs: 8
seed: 0
val_fraction: 0.1
patience: 3
mirror: true
init_from: out/il_data/runs/mem_round3/best.pt
checkpoint_dir: out/il_data/runs/mem_scan0
threads: 2
progress: false
torchscript: true
