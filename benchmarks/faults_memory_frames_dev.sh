#!/usr/bin/env bash
# Issue 23, session 23: the dev-seed check of CollisionMonitorConfig.memory_frames = both / degraded (candidate fixes
# of the collision found in the seed-810 judgement) against the default `one`, on dev seed 800 (never a judgement
# seed). `both` was run first (none: a price of 1.7 points, timeouts at doors); `degraded` came from it; its faults
# run showed two lidar_blackout contacts at 1.6 cm/s (the approach rule let a robot creep into a corner seen as one
# return), fixed by approach_check_travel and approach_touch_gap: `fix_*` runs the monitor's defaults after that.
#   none, 100 episodes per controller, one, degraded and both (paired: the price of the change without faults);
#   the faults where the two memory frames disagree most, 50 per controller: both (collisions), and one on the two
#   odometry faults (where the wheel-odometry frame is the wrong one: the price of `both` under faults).
# Env: W (workers, default 2), OUT (default out/dev800), LIDARNAV (default .venv/bin/lidarnav). Resumable.
# Report: python benchmarks/faults_report.py $OUT/both_faults   (and $OUT/both_none: collisions per cell)
#         python benchmarks/faults_report.py --versus $OUT/one_none $OUT/both_none --versus $OUT/one_odom $OUT/both_faults
set -euo pipefail
W="${W:-2}"; OUT="${OUT:-out/dev800}"; LIDARNAV="${LIDARNAV:-.venv/bin/lidarnav}"
mkdir -p "$OUT"
run() {  # name, then eval faults arguments
  local name="$1"; shift
  [ -f "$OUT/$name.done" ] && return 0
  echo "$(date -u +%FT%TZ) $name commit $(git rev-parse --short HEAD) host $(hostname)" >> "$OUT/environment.log"
  "$LIDARNAV" eval faults --controller all --seed 800 --safety "$@" --workers "$W" --out "$OUT/$name" --progress \
    --json > "$OUT/$name.json" 2>> "$OUT/$name.log"
  touch "$OUT/$name.done"
}
BOTH=(--set 'safety_params={memory_frames: both}')
DEGR=(--set 'safety_params={memory_frames: degraded}')
FAULTS=lidar_dropout_90,lidar_frozen,lidar_blackout,glass,black_surfaces,odom_slip,odom_scale
run one_none --faults none --episodes 100
# from commit 9cde248 on (the approach rule's creep and one-return fixes, defaults): `fix` = the default monitor
run fix_none --faults none --episodes 100
run fix_faults --faults "$FAULTS" --episodes 50
run degraded_none --faults none --episodes 100 "${DEGR[@]}"
run degraded_faults --faults "$FAULTS" --episodes 50 "${DEGR[@]}"
run both_none --faults none --episodes 100 "${BOTH[@]}"
run one_none --faults none --episodes 100
run both_faults --faults "$FAULTS" --episodes 50 "${BOTH[@]}"
run one_odom --faults odom_slip,odom_scale --episodes 50
