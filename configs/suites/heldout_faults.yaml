# A published table (docs/BENCHMARKS.md, "Suites"): the classic navigator and the shipped paper-000 model on held-out
# worlds (seeds >= 10^9, never training worlds), without a fault and under two of the fault registry's faults.
#   lidarnav bench suite configs/suites/heldout_faults.yaml --out out/suite_heldout_faults --workers 2 --json
# 3 kinds x 4 world seeds x 2 controllers x 3 faults x 2 episodes = 144 episodes; realism on, sensed map (classic),
# scan-matching pose, collision monitor off.
name: heldout_faults
worlds:
  kinds: [corridor, office, hall]
  seeds: [1000900001, 1000900002, 1000900003, 1000900004]
controllers: [dwa, il-cnn-scan]
faults: [none, lidar_dropout_50, cmd_latency_200ms]
episodes_per_cell: 2
episode_seed: 24
config: {max_leg: 8.0}
