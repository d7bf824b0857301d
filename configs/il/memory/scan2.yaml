# il-cnn with memory + scan points, DAgger round 2 of the scan model: + tours driven by the scan1 model (beta 0,
# the expert labels every step and takes over only when the learner stalls): 20 worlds of each kind at seed 9, and
# 20 more office worlds at seed 10 (offices were its weakest kind on the seed-0 selection set, 0.74).
# Data:  lidarnav dataset collect --kinds corridor,office,hall --worlds 20 --seed 9 --out out/il_data/scan_dagger_r2 --workers 2 --compress --learner out/il_data/runs/mem_scan1/best.pt --beta 0.0
#        lidarnav dataset collect --kinds office --worlds 20 --seed 10 --out out/il_data/scan_dagger_r2o --workers 2 --compress --learner out/il_data/runs/mem_scan1/best.pt --beta 0.0
# Train: lidarnav train il --config configs/il/memory/scan2.yaml
dataset: [out/il_data/expert_s1, out/il_data/mem_dagger_r4, out/il_data/mem_dagger_r4b, out/il_data/scan_dagger_r1, out/il_data/scan_dagger_r2, out/il_data/scan_dagger_r2o]
dataset_split: train
model: {kind: navcnn, size: compact-memory-scan, overrides: {}}
target_source: gt
lr: 0.0002
batch_size: 64
epochs: 5
seed: 0
val_fraction: 0.1
patience: 2
mirror: true
init_from: out/il_data/runs/mem_scan1/best.pt
checkpoint_dir: out/il_data/runs/mem_scan2
threads: 2
progress: false
torchscript: true
