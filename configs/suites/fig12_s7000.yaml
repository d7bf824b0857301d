# Paper 004's Fig. 12 table (docs/BENCHMARKS.md, "Detours, yielding movers and forklift lanes": fresh world seeds
# 7000-7199) as a suite:
#   lidarnav bench suite configs/suites/fig12_s7000.yaml --out out/suite_fig12_s7000 --workers 2 --json
# The crawler in the obstacle warehouse, floor-level obstacles (static) and also walking people and forklifts
# (dynamic), perceiving them with the 3D pipeline or a 2D LiDAR; estimated pose, realism layer; no collision
# monitor. The records are eval obstacles's own (OUT/obstacles_SENSOR_SCENE.jsonl).
name: fig12_s7000
evaluation: obstacles
controllers: [3d, 2d]
scenes: [static, dynamic]
episodes: 200
seed: 7000
