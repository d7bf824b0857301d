#!/usr/bin/env bash
# Issue 23's registered judgement of the collision monitor, as one resumable command per part.
#   bash benchmarks/faults_judgement.sh on     # the matrix: every controller x every fault, 100 episodes per cell,
#                                              # fresh seed 812, monitor on (12,600 episodes)
#   bash benchmarks/faults_judgement.sh off    # the same episodes' `none` cells without the monitor (600)
#   bash benchmarks/faults_judgement.sh price  # seed 813, `none` cells, 300 per controller, monitor on and off (3,600)
#   bash benchmarks/faults_judgement.sh all    # on, off, price in turn
#   bash benchmarks/faults_judgement.sh save     # the records so far, gzipped, into benchmarks/results/judgement/
#   bash benchmarks/faults_judgement.sh restore  # them back into $OUT (a new machine resumes where the last stopped)
#   bash benchmarks/faults_judgement.sh autosave # save + git commit of $RES every INTERVAL s (1200) while a run goes on
# Env: MATRIX_SEED (812), PRICE_SEED (813): the fresh seeds, parts named on<seed> / off<seed> (810 / 811 were the
# judgement of the monitor before memory_frames "degraded", commit da25cd3: stopped at its first collision);
# W (workers, default 2), OUT (results folder, default out/judge), LIDARNAV (the CLI, default .venv/bin/lidarnav;
# to run a frozen worktree: cd into it and set PYTHONPATH=$PWD). Every part resumes from its records.
# Reports: python benchmarks/faults_report.py $OUT/on810 --off $OUT/off810
#          python benchmarks/faults_report.py --pair $OUT/on810 $OUT/off810 --pair $OUT/on811 $OUT/off811
set -euo pipefail
W="${W:-2}"
MS="${MATRIX_SEED:-812}"  # the matrix's fresh seed (and its `none` cells without the monitor)
PS="${PRICE_SEED:-813}"   # the price run's fresh seed
OUT="${OUT:-out/judge}"
LIDARNAV="${LIDARNAV:-.venv/bin/lidarnav}"
mkdir -p "$OUT"
environment() {  # where each part ran: records are reproducible only on the same builds and CPU
  local py; py="$(dirname "$LIDARNAV")/python"
  echo "$(date -u +%FT%TZ) $1 commit $(git rev-parse --short HEAD 2>/dev/null || echo ?) host $(hostname)" \
       "cpu '$(lscpu 2>/dev/null | sed -n 's/^Model name: *//p' | head -1)'" \
       "avx512 $(grep -q avx512f /proc/cpuinfo && echo yes || echo no)" \
       "$("$py" -c 'import numpy, scipy, numba; print("numpy", numpy.__version__, "scipy", scipy.__version__, "numba", numba.__version__)' 2>/dev/null)" \
       >> "$OUT/environment.log"
}
run() {  # name, then eval faults arguments
  local name="$1"; shift
  [ -f "$OUT/$name.done" ] && return 0
  environment "$name"
  "$LIDARNAV" eval faults "$@" --workers "$W" --out "$OUT/$name" --progress --json > "$OUT/$name.json" 2>> "$OUT/$name.log"
  touch "$OUT/$name.done"
}
RES="${RES:-benchmarks/results/judgement}"
save() {  # finished cells once (they never change), the unfinished cell's episodes each time
  local d name f
  for d in "$OUT"/on[0-9]* "$OUT"/off[0-9]*; do
    [ -d "$d/cells" ] || continue
    name="$(basename "$d")"; mkdir -p "$RES/$name"
    for f in "$d"/cells/*.json "$d"/cells/matrix.partial.jsonl; do
      [ -f "$f" ] || continue
      if [ "${f##*.}" = json ] && [ -f "$RES/$name/$(basename "$f").gz" ]; then continue; fi
      # a copy first: the unfinished cells' file grows while the run goes on (a torn last line is read as absent);
      # the episodes of finished cells are dropped from it (the rerun skips those cells)
      if [ "${f##*.}" = jsonl ]; then
        for c in "$d"/cells/*__*.json; do
          [ -f "$c" ] || continue
          c="$(basename "$c" .json)"; printf '{"task":"%s/%s/\n' "${c%%__*}" "${c#*__}"
        done > "$RES/$name/.finished"
        cp "$f" "$RES/$name/.snapshot"
        if [ -s "$RES/$name/.finished" ]; then
          grep -v -F -f "$RES/$name/.finished" "$RES/$name/.snapshot" > "$RES/$name/.kept" || true
          mv "$RES/$name/.kept" "$RES/$name/.snapshot"
        fi
      else
        cp "$f" "$RES/$name/.snapshot"
      fi
      gzip -9 -n -c "$RES/$name/.snapshot" > "$RES/$name/$(basename "$f").gz.tmp" \
        && mv "$RES/$name/$(basename "$f").gz.tmp" "$RES/$name/$(basename "$f").gz"
      rm -f "$RES/$name/.snapshot" "$RES/$name/.finished"
    done
    [ -f "$d/cells/matrix.partial.jsonl" ] || rm -f "$RES/$name/matrix.partial.jsonl.gz"
    [ -f "$OUT/$name.done" ] && touch "$RES/$name/DONE"
  done
  [ -f "$OUT/environment.log" ] && cp "$OUT/environment.log" "$RES/environment.log"
  return 0
}
restore() {
  local d name f
  for d in "$RES"/*/; do
    [ -d "$d" ] || continue
    name="$(basename "$d")"; mkdir -p "$OUT/$name/cells"
    for f in "$d"*.gz; do
      [ -f "$f" ] || continue
      gunzip -c "$f" > "$OUT/$name/cells/$(basename "$f" .gz)"
    done
  done
  [ -f "$RES/environment.log" ] && cat "$RES/environment.log" >> "$OUT/environment.log"
  return 0
}
autosave() {  # save and commit the records every INTERVAL s while a judgement runs (a session can be cut any time)
  local interval="${INTERVAL:-1200}"
  while :; do
    sleep "$interval"
    save
    git add -- "$RES" && git commit -q -m "judgement records so far ($(date -u +%FT%TZ), autosave)" -- "$RES" || true
    pgrep -f "eval faults" > /dev/null || break
  done
}
part="${1:-all}"
case "$part" in
  on|all) run "on$MS" --controller all --faults all --episodes 100 --seed "$MS" --safety ;;&
  off|all) run "off$MS" --controller all --faults none --episodes 100 --seed "$MS" ;;&
  price|all) # monitor on and off side by side (half the workers each), so their pairs share a machine
             W0="$W"; W=$(( W0 > 1 ? W0 / 2 : 1 ))
             run "on$PS" --controller all --faults none --episodes 300 --seed "$PS" --safety &
             run "off$PS" --controller all --faults none --episodes 300 --seed "$PS" &
             wait; W="$W0" ;;
  save) save ;;
  restore) restore ;;
  autosave) autosave ;;
  on|off) ;;
  *) echo "usage: $0 on|off|price|all|save|restore|autosave" >&2; exit 2 ;;
esac
