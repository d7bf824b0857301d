# Paper 001's Table 1 closed loop (issue 20) as a suite, once the decision models of benchmarks/p001_pipeline.sh exist:
#   lidarnav bench suite configs/suites/p001_table1.yaml --out out/suite_p001_table1 --workers 2 --json
# 100 unseen street worlds of evaluation seed 2 (seeds 1 and 700 were smokes), LiDAR odometry, the pan-tilt frames
# in the 3D map: the classic frontier baseline, the fixed normal behaviour and the DQN decisions (the model path is
# relative to the folder the command runs in, the repository root).
name: p001_table1
evaluation: 3dmrm
controllers: [frontier, normal, dqn=out/p001/dqn_w1.0]
kinds: [street]
episodes: 100
seed: 2
localization: lidar_odometry
pantilt_map: true
