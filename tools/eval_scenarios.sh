#!/usr/bin/env bash
# Accuracy per scenario: for each synthetic scenario, a short drive (FRAMES live frames, no panoramas) is
# synthesized, replayed losslessly with the given config and scored against the truth. Prints a table of lane F1
# at 3 and 5 px for SafeDrive and for lane detection on the live frame alone.
#   tools/eval_scenarios.sh [CONFIG (default config/default.yaml)] [FRAMES (default 60)] [WORK_DIR]
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
config=${1:-config/default.yaml}
frames=${2:-60}
work=${3:-$(mktemp -d /tmp/safedrive-scenarios.XXXXXX)}
bin=build/release/safedrive
[ -x "$bin" ] || { echo "eval_scenarios: build first (tools/bootstrap.sh): $bin missing" >&2; exit 1; }
printf '%-8s %14s %14s %14s %14s\n' scenario "SafeDrive@3px" "SafeDrive@5px" "live-only@3px" "live-only@5px"
for s in clear worn snow night fog mixed; do
  d="$work/$s"
  "$bin" synth --scenario "$s" --out "$d/drive" --frames "$frames" --set panoramas.enabled=false --quiet > /dev/null
  "$bin" replay --video "$d/drive/live/video.mp4" --frames-csv "$d/drive/live/frame_times.csv" \
    --poses "$d/drive/live/gps.csv" --imu "$d/drive/live/imu.csv" --db-dir "$d/drive/db" --fov 75 \
    --config "$config" --out "$d/run" --no-progress > "$d/replay.log"
  "$bin" eval --truth "$d/drive" --run "$d/run" > "$d/eval.log"
  /usr/bin/python3 - "$d/run/metrics.json" "$s" <<'PY'
import json, sys
m = json.load(open(sys.argv[1]))["summary"]
f = lambda k, x: ("%.3f" % m[k][x]) if m.get(k) and m[k].get(x) is not None else "-"
print("%-8s %14s %14s %14s %14s" % (sys.argv[2], f("system", "f1_3px"), f("system", "f1_5px"),
                                    f("baseline", "f1_3px"), f("baseline", "f1_5px")))
PY
done
echo "work folder: $work"
