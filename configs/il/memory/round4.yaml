# il-cnn with memory, DAgger round 4: the round-3 model (the il-cnn-memory shipped on 2026-12-20, bit-identical) drives (beta 0, takeovers only),
# 20 worlds of each kind + 20 more offices and halls (the kinds it fails most); aggregated with the expert tours.
# Data:  lidarnav dataset collect --kinds corridor,office,hall --worlds 20 --seed 5 --out out/il_data/mem_dagger_r4 --workers 2 --compress --learner il-cnn-memory --beta 0.0
#        lidarnav dataset collect --kinds office,hall --worlds 20 --seed 6 --out out/il_data/mem_dagger_r4b --workers 2 --compress --learner il-cnn-memory --beta 0.0
# Train: lidarnav train il --config configs/il/memory/round4.yaml   (needs out/il_data/runs/mem_round3/best.pt: the shipped il-cnn-memory.pt)
# Result: 0.833 on the seed-0 selection set (round 3: 0.867), not better; not shipped.
dataset: [out/il_data/expert_s1, out/il_data/mem_dagger_r4, out/il_data/mem_dagger_r4b]
dataset_split: train
model: {kind: navcnn, size: compact-memory, overrides: {}}
target_source: gt
lr: 0.0003
batch_size: 64
epochs: 6
seed: 0
val_fraction: 0.1
patience: 2
mirror: true
init_from: out/il_data/runs/mem_round3/best.pt
checkpoint_dir: out/il_data/runs/mem_round4
threads: 2
progress: false
torchscript: true
