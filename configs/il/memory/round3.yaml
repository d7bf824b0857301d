# il-cnn with memory, DAgger round 3: + DAgger tours driven by the memory round-2 model (beta 0, takeovers only).
# Data:  lidarnav dataset collect --kinds corridor,office,hall --worlds 20 --seed 4 --out out/il_data/mem_dagger_r3 --workers 2 --compress --learner out/il_data/runs/mem_round2/best.pt --beta 0.0
# Train: lidarnav train il --config configs/il/memory/round3.yaml
dataset: [out/il_data/expert_s1, out/il_data/mem_dagger_r1, out/il_data/mem_dagger_r2, out/il_data/mem_dagger_r3]
dataset_split: train
model: {kind: navcnn, size: compact-memory, overrides: {}}
target_source: gt
lr: 0.0005
batch_size: 64
epochs: 8
seed: 0
val_fraction: 0.1
patience: 3
mirror: true
init_from: out/il_data/runs/mem_round2/best.pt
checkpoint_dir: out/il_data/runs/mem_round3
threads: 2
progress: false
torchscript: true
