#!/usr/bin/env bash
# Paper 001's decision layer end to end (issue 20), as resumable parts:
#   bash benchmarks/p001_pipeline.sh collect      # oracle missions in training worlds (seed 10, 40), traced: the data
#   bash benchmarks/p001_pipeline.sh heldout      # oracle missions in other training-split worlds (seed 11, 14):
#                                                 # the held-out decisions (>= 600) that select the model
#   bash benchmarks/p001_pipeline.sh train        # supervised dnn / rnn / lstm (Table 2) and offline DQNs
#   bash benchmarks/p001_pipeline.sh select       # every model on the held-out decisions, paired
#   bash benchmarks/p001_pipeline.sh tables DQN   # Tables 1-2: closed loop in unseen worlds (test split, seed 2)
# Env: W (workers, default 1), OUT (default out/p001), LIDARNAV (default .venv/bin/lidarnav), PY (.venv/bin/python).
# The missions: street worlds, LiDAR odometry, the pan-tilt frames in the 3D map, 20 % random decisions in the
# collection so the DQN sees the other behaviours' outcomes. Seeds 1 and 700 were smokes; the tables use seed 2.
set -euo pipefail
W="${W:-1}"
OUT="${OUT:-out/p001}"
LIDARNAV="${LIDARNAV:-.venv/bin/lidarnav}"
PY="${PY:-.venv/bin/python}"
mkdir -p "$OUT"
mission() {  # seed, episodes, record file
  "$LIDARNAV" eval 3dmrm --decider oracle --split train --trace --explore-eps 0.2 --kinds street --episodes "$2" \
    --seed "$1" --localization lidar_odometry --pantilt-map --workers "$W" --records "$3" --json >> "$OUT/missions.log"
}
TRAIN="$OUT/oracle_train_s10.jsonl"
VAL="$OUT/oracle_train_s11.jsonl"
case "${1:-}" in
  collect) mission 10 40 "$TRAIN" ;;
  heldout) mission 11 14 "$VAL" ;;
  train)
    for a in dnn rnn lstm; do
      [ -f "$OUT/$a/done" ] || { "$LIDARNAV" train decision-sup --arch "$a" --data "$TRAIN" --val "$VAL" \
                                   --out "$OUT/$a" >> "$OUT/train.log" && touch "$OUT/$a/done"; }
    done
    for w in 1.0 0.3; do
      [ -f "$OUT/dqn_w$w/done" ] || { "$LIDARNAV" train decision-offline --data "$TRAIN" --demo-weight "$w" \
                                        --out "$OUT/dqn_w$w" >> "$OUT/train.log" && touch "$OUT/dqn_w$w/done"; }
    done ;;
  select)
    "$LIDARNAV" eval decisions --data "$VAL" --model "$OUT/dqn_w1.0" --model "$OUT/dqn_w0.3" --model "$OUT/dnn" \
      --model "$OUT/rnn" --model "$OUT/lstm" --json | tee "$OUT/select.json" ;;
  tables)
    [ -n "${2:-}" ] || { echo "tables needs the selected DQN folder" >&2; exit 2; }
    "$PY" benchmarks/bench_3dmrm_tables.py --dqn "$2" --sup "$OUT/lstm" --sup "$OUT/dnn" --sup "$OUT/rnn" \
      --val "$VAL" --episodes 100 --seed 2 --localization lidar_odometry --pantilt-map --workers "$W" \
      --out "$OUT/tables" | tee "$OUT/tables.log" ;;
  *) echo "usage: $0 collect|heldout|train|select|tables DQN" >&2; exit 2 ;;
esac
