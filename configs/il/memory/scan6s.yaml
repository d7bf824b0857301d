# il-cnn with memory + scan points, DAgger round 4 of the scan model, aimed at episode starts: held-out episodes
# start from rest with an empty memory and a goal 3-12 m away, while a 6-stop tour starts from rest once in six
# legs; 40 of scan2's 93 held-out collisions (seeds 7 + 8) came in the first 6 s. Tours driven by the scan2 model
# (beta 0; the expert labels every step and takes over near a collision), two stops, cut after 100 samples (10 s):
# 120 worlds of each kind at seeds 13 and 15, and 120 more office worlds at seed 14 (offices: 0.80 held-out).
# Data:  lidarnav dataset collect --kinds corridor,office,hall --worlds 120 --seed 13 --out out/il_data/scan_dagger_s1 --workers 2 --compress --learner out/il_data/runs/mem_scan2/best.pt --beta 0.0 --set n_waypoints=2 --set max_steps=100
#        lidarnav dataset collect --kinds office --worlds 120 --seed 14 --out out/il_data/scan_dagger_s1o --workers 2 --compress --learner out/il_data/runs/mem_scan2/best.pt --beta 0.0 --set n_waypoints=2 --set max_steps=100
#        lidarnav dataset collect --kinds corridor,office,hall --worlds 120 --seed 15 --out out/il_data/scan_dagger_s2 --workers 2 --compress --learner out/il_data/runs/mem_scan2/best.pt --beta 0.0 --set n_waypoints=2 --set max_steps=100
# Train: lidarnav train il --config configs/il/memory/scan6s.yaml
dataset: [out/il_data/expert_s1, out/il_data/mem_dagger_r4, out/il_data/mem_dagger_r4b, out/il_data/scan_dagger_r1, out/il_data/scan_dagger_r2, out/il_data/scan_dagger_r2o, out/il_data/scan_dagger_r3, out/il_data/scan_dagger_r3o, out/il_data/scan_dagger_s1, out/il_data/scan_dagger_s1o, out/il_data/scan_dagger_s2]
dataset_split: train
model: {kind: navcnn, size: compact-memory-scan, overrides: {}}
target_source: gt
lr: 0.0001
batch_size: 64
epochs: 4
seed: 0
val_fraction: 0.1
patience: 2
mirror: true
init_from: out/il_data/runs/mem_scan2/best.pt
checkpoint_dir: out/il_data/runs/mem_scan6s
threads: 2
progress: false
torchscript: true
