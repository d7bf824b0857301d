# The BARN table (docs/BENCHMARKS.md, "BARN") as a suite:
#   lidarnav bench suite configs/suites/barn_real.yaml --out out/suite_barn_real --workers 2 --json
# Every shipped BARN world x 10 trials with the official rules (eval barn: trial seeds, 1 m goal circle, the clock
# from 0.1 m of motion, 100 s limit), the Jackal's UST-10LX, DWA + A* on the sensed map, scan-matching pose, realism
# on. The trials are eval barn's own (OUT/barn_dwa.json is `lidarnav eval barn ... --out` of the same settings).
name: barn_real
evaluation: barn
data: data:barn
controllers: [dwa]
worlds: all
trials: 10
seed: 0
