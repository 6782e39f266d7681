#!/usr/bin/env bash
# Accuracy per scenario: for each synthetic scenario, a short drive (FRAMES live frames, no panoramas) is
# synthesized, replayed losslessly with the given config and scored against the truth. Prints a table per
# scenario: lane F1 at 3 and 5 px, the share of frames with an alignment and the median lateral lane error in
# metres 10 m ahead (with the share of truth lines missed there), for SafeDrive and for lane detection on the
# live frame alone (the same config's detector).
#   tools/eval_scenarios.sh [CONFIG (default config/default.yaml)] [FRAMES (default 60)] [WORK_DIR] [SEED (1)]
#   SCENARIOS="worn snow" tools/eval_scenarios.sh ...   only these scenarios
# Drives are cached in WORK_DIR (keyed by frames and seed), so configs can be compared on the same drives.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
config=${1:-config/default.yaml}
frames=${2:-60}
work=${3:-$(mktemp -d /tmp/safedrive-scenarios.XXXXXX)}
seed=${4:-1}
scenarios=${SCENARIOS:-clear worn snow night fog mixed}
bin=${SAFEDRIVE_BIN:-build/release/safedrive}
[ -x "$bin" ] || { echo "eval_scenarios: build first (tools/bootstrap.sh): $bin missing" >&2; exit 1; }
printf '%-8s %5s | %9s %9s %8s %13s | %9s %9s %13s\n' scenario seed "F1@3px" "F1@5px" aligned "lat10m(miss)" \
  "live@3px" "live@5px" "lat10m(miss)"
for s in $scenarios; do
  d="$work/$s"
  # A drive synthesized before into the same WORK_DIR with the same frames and seed is reused.
  stamp="$d/drive/.eval_scenarios.$frames.$seed"
  if [ ! -f "$stamp" ]; then
    rm -rf "$d/drive"
    "$bin" synth --scenario "$s" --out "$d/drive" --frames "$frames" --seed "$seed" \
      --set panoramas.enabled=false --quiet > /dev/null
    touch "$stamp"
  fi
  rm -rf "$d/run"
  "$bin" replay --video "$d/drive/live/video.mp4" --frames-csv "$d/drive/live/frame_times.csv" \
    --poses "$d/drive/live/gps.csv" --imu "$d/drive/live/imu.csv" --db-dir "$d/drive/db" --fov 75 \
    --config "$config" --out "$d/run" --no-progress > "$d/replay.log"
  "$bin" eval --truth "$d/drive" --run "$d/run" --config "$config" > "$d/eval.log"
  /usr/bin/python3 - "$d/run/metrics.json" "$s" "$seed" <<'PY'
import json, sys
m = json.load(open(sys.argv[1]))["summary"]
f = lambda k, x: ("%.3f" % m[k][x]) if m.get(k) and m[k].get(x) is not None else "-"
def lat(k):
    j = m.get(k) or {}
    med, miss = j.get("median"), j.get("missed_fraction")
    return "%.3f(%.2f)" % (med if med is not None else float("nan"), miss if miss is not None else float("nan"))
al = m.get("aligned_fraction")
print("%-8s %5s | %9s %9s %8s %13s | %9s %9s %13s" % (
    sys.argv[2], sys.argv[3], f("system", "f1_3px"), f("system", "f1_5px"),
    "%.2f" % al if al is not None else "-", lat("system_lateral_error"),
    f("baseline", "f1_3px"), f("baseline", "f1_5px"), lat("baseline_lateral_error")))
PY
done
echo "work folder: $work"
