# DAgger round 2: expert tours + both DAgger rounds (round 2 driven by the round-1 model, beta 0.1), warm start from round 1.
# Data:  lidarnav dataset collect --kinds corridor,office,hall --worlds 20 --seed 3 --out out/il_data/dagger_r2 --workers 2 --compress --learner out/il_data/runs/round1/best.pt --beta 0.1
# Train: lidarnav train il --config configs/il/dagger/round2.yaml
dataset: [out/il_data/expert_s1, out/il_data/dagger_r1, out/il_data/dagger_r2]
dataset_split: train
model: {kind: navcnn, size: compact, overrides: {}}
target_source: gt
lr: 0.0005
batch_size: 64
epochs: 5
seed: 0
val_fraction: 0.1
patience: 3
mirror: true
init_from: out/il_data/runs/round1/best.pt
checkpoint_dir: out/il_data/runs/round2
threads: 2
progress: false
torchscript: true
