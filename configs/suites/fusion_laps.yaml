# Paper 002's Tables 5-6 (closed loop; docs/BENCHMARKS.md, "Paper 002 fusion") as a suite:
#   lidarnav bench suite configs/suites/fusion_laps.yaml --out out/suite_fusion_laps --workers 2 --json
# The expert (pure pursuit on the true pose: the paper's human row) and the shipped NetGatedDropout, 4 laps each of
# unseen corridor_loop floors (seed 1, alternately ccw / cw), clean and with one modality off; realism layer +
# PwmActuator; the network sees only camera + LiDAR. The records are eval fusion-laps's own.
name: fusion_laps
evaluation: fusion-laps
controllers: [expert, fusion-gated-dropout]
faults: [clean, camera_off, lidar_off]
laps: 4
seed: 1
