# Issue 19's unseen-world table (docs/BENCHMARKS.md, "TD3 + IDLE": 1,000 episodes, evaluation seed 7) as a suite,
# for a TD3 actor trained with `lidarnav train td3 --config configs/td3/wide.yaml` (no td3-nav is shipped yet):
#   lidarnav bench suite configs/suites/td3_unseen.yaml --out out/suite_td3_unseen --workers 2 --json
# 100 unseen worlds of the model's kinds, random start/goal 1-8 m apart, realism on; the actor's goal from wheel
# odometry (the robot's estimate) and, for comparison, from the true pose. The model path is relative to the
# folder the command runs in (the repository root).
name: td3_unseen
evaluation: rl
controllers: [out/td3/wide_s0/best.pt]
faults: [odometry, ground_truth]
episodes: 1000
seed: 7
pool: 100
chunk: 100
