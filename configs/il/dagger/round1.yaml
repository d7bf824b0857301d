# DAgger round 1: expert tours + DAgger tours driven by the round-0 model (beta 0.3), warm start from round 0.
# Data:  lidarnav dataset collect --kinds corridor,office,hall --worlds 20 --seed 2 --out out/il_data/dagger_r1 --workers 2 --compress --learner out/il_data/runs/round0/best.pt --beta 0.3
# Train: lidarnav train il --config configs/il/dagger/round1.yaml
dataset: [out/il_data/expert_s1, out/il_data/dagger_r1]
dataset_split: train
model: {kind: navcnn, size: compact, overrides: {}}
target_source: gt
lr: 0.0005
batch_size: 64
epochs: 8
seed: 0
val_fraction: 0.1
patience: 3
mirror: true
init_from: out/il_data/runs/round0/best.pt
checkpoint_dir: out/il_data/runs/round1
threads: 2
progress: false
torchscript: true
