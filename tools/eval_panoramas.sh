#!/usr/bin/env bash
# The heading/pitch search against panoramas (issue 9): a synthetic drive is synthesized with its 360-degree
# panoramas (every panoramas.spacing_m metres, camera panoramas.camera_height_m above the road, as a Street View
# car), the panoramas are imported into an imagery store (`db import`, the camera height as its own field), and
# the degraded live drive is replayed losslessly against that store with the angle search off and on
# (`search.angle_search` none / bisection), with the paper's config, and against the drive's own database folder
# (perspective frames every 2 m) for comparison. Every run is scored against the simulator's truth. Prints one
# line per run: lane F1 at 3 and 5 px, the share of frames aligned, the seconds the replay took, and the
# live-only figure (the same config's detector on the live frame alone).
#   tools/eval_panoramas.sh [SCENARIO (worn)] [FRAMES (60)] [WORK_DIR] [SEED (1)]
# Drives are cached in WORK_DIR (keyed by scenario, frames and seed).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
scenario=${1:-worn}
frames=${2:-60}
work=${3:-$(mktemp -d /tmp/safedrive-panoramas.XXXXXX)}
seed=${4:-1}
bin=${SAFEDRIVE_BIN:-build/release/safedrive}
[ -x "$bin" ] || { echo "eval_panoramas: build first (tools/bootstrap.sh): $bin missing" >&2; exit 1; }
d="$work/$scenario-$frames-$seed"
if [ ! -f "$d/.done" ]; then
  rm -rf "$d"
  "$bin" synth --scenario "$scenario" --out "$d/drive" --frames "$frames" --seed "$seed" \
    --set panoramas.enabled=true --quiet > /dev/null
  # The panoramas' index gives alt = the capture camera's height above the synthetic road (its ground is at
  # altitude 0); the store keeps it as the camera height.
  awk -F, 'NR == 1 { print $0 ",camera_height_m"; next } { print $0 "," $5 }' \
    "$d/drive/panoramas/index.csv" > "$d/panoramas.csv"
  "$bin" db import --dir "$d/drive/panoramas" --poses "$d/panoramas.csv" --out "$d/panoramas.sqlite" \
    --no-progress > /dev/null
  touch "$d/.done"
fi
printf '%-28s %5s | %7s %7s %7s %7s | %8s\n' run seed "F1@3px" "F1@5px" aligned "time_s" "live@3px"
run() {  # NAME CONFIG DB_ARGS [SETS...]
  local name=$1 config=$2 db=$3
  shift 3
  local out="$d/run-${name//[^a-z0-9]/_}" sets=()
  for s in "$@"; do sets+=(--set "$s"); done
  rm -rf "$out"
  local t0=$SECONDS
  # shellcheck disable=SC2086
  "$bin" replay --video "$d/drive/live/video.mp4" --frames-csv "$d/drive/live/frame_times.csv" \
    --poses "$d/drive/live/gps.csv" --imu "$d/drive/live/imu.csv" $db --fov 75 --config "$config" \
    "${sets[@]}" --out "$out" --no-progress > "$out.log" 2>&1
  local secs=$((SECONDS - t0))
  "$bin" eval --truth "$d/drive" --run "$out" --config "$config" > "$out.eval.log"
  /usr/bin/python3 - "$out/metrics.json" "$name" "$seed" "$secs" <<'PY'
import json, sys
m = json.load(open(sys.argv[1]))["summary"]
f = lambda k, x: ("%.3f" % m[k][x]) if m.get(k) and m[k].get(x) is not None else "-"
al = m.get("aligned_fraction")
print("%-28s %5s | %7s %7s %7s %7s | %8s" % (sys.argv[2], sys.argv[3], f("system", "f1_3px"), f("system", "f1_5px"),
      "%.2f" % al if al is not None else "-", sys.argv[4], f("baseline", "f1_3px")))
PY
}
run "panoramas, angle search off" config/default.yaml "--db $d/panoramas.sqlite" search.angle_search=none
run "panoramas, angle search on" config/default.yaml "--db $d/panoramas.sqlite" search.angle_search=bisection
run "panoramas, paper config" config/paper.yaml "--db $d/panoramas.sqlite"
run "db folder (every 2 m)" config/default.yaml "--db-dir $d/drive/db"
echo "work folder: $d"
