# Worlds no generator made (issue 24 / issue 26): ten BARN worlds (1, 25, 50, ... 275 of the 250 shipped), the classic
# navigator against the shipped mapless il-cnn-scan on the same start/goal pairs (3-12 m legs drawn in each world's
# free space, as `lidarnav eval il --worlds` draws them); realism on, scan-matching pose, the P3-DX of paper 000.
#   lidarnav bench suite configs/suites/barn_worlds.yaml --out out/suite_barn_worlds --workers 2 --json
name: barn_worlds
worlds:
  files: [
    data:barn/worlds/world_1.world.gz,
    data:barn/worlds/world_25.world.gz,
    data:barn/worlds/world_50.world.gz,
    data:barn/worlds/world_75.world.gz,
    data:barn/worlds/world_100.world.gz,
    data:barn/worlds/world_125.world.gz,
    data:barn/worlds/world_175.world.gz,
    data:barn/worlds/world_200.world.gz,
    data:barn/worlds/world_225.world.gz,
    data:barn/worlds/world_275.world.gz,
  ]
controllers: [dwa, il-cnn-scan]
faults: [none]
episodes_per_cell: 3
episode_seed: 0
config: {localization: scan_matching}
