# A small suite (issue 24): 2 world kinds x 2 world seeds x 2 controllers x 2 faults x 2 episodes = 32 episodes.
#   lidarnav bench suite configs/suites/faults_small.yaml --out out/suite_faults_small --workers 2
# dwa / pure-pursuit: the classic navigator (A* on its sensed map, scan-matching pose, realism layer on) with that
# local controller. Faults: lidarnav.sim.faults.FAULTS ("none": no fault).
name: faults_small
worlds:
  kinds: [office, cluttered]
  seeds: [11, 12]
controllers: [dwa, pure-pursuit]
faults: [none, lidar_dropout_50]
episodes_per_cell: 2
