#!/usr/bin/env bash
# Soak run (issue 8; on purpose, not in CI): MINUTES (default 30) of real-time replay in one process, the
# demo's worn drive (300 frames, 15 fps, seed 1) played end to end again and again (`replay --loop`). The
# process's resident memory is sampled every 5 s; at the end the script prints the RSS and the end-to-end
# p99 latency of the first and of the last 5 minutes (a quarter of the run for runs under 20 minutes) and
# whether each pair is within 10 % of each other. Exits 1 when one is not.
#   tools/soak.sh [MINUTES] [WORK_DIR (default out/soak)]
# Needs the release build (tools/bootstrap.sh or tools/test.sh). The drive is synthesized into WORK_DIR
# once and reused.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
minutes=${1:-30}
work=${2:-out/soak}
bin=build/release/safedrive
[ -x "$bin" ] || { echo "soak: build first (tools/bootstrap.sh): $bin missing" >&2; exit 1; }
case "$minutes" in '' | *[!0-9]*) echo "soak: MINUTES must be a whole number, got '$minutes'" >&2; exit 2 ;; esac
[ "$minutes" -ge 2 ] || { echo "soak: MINUTES must be at least 2" >&2; exit 2; }
mkdir -p "$work"
drive="$work/drive"
if [ ! -f "$drive/.soak" ]; then
  rm -rf "$drive"
  echo "soak: synthesizing the worn drive into $drive (once)"
  "$bin" synth --scenario worn --seed 1 --out "$drive" --set panoramas.enabled=false --quiet > /dev/null
  touch "$drive/.soak"
fi
# Passes: the drive's length from its frame times (first to last plus one interval), rounded up.
passes=$(/usr/bin/python3 - "$drive/live/frame_times.csv" "$minutes" <<'PY'
import csv, math, sys
t = [float(r["pts_time_s"]) for r in csv.DictReader(open(sys.argv[1]))]
period = t[-1] - t[0] + (t[-1] - t[0]) / max(1, len(t) - 1)
print(max(1, math.ceil(float(sys.argv[2]) * 60 / period)))
PY
)
run="$work/run"
rm -rf "$run"
mkdir -p "$run"
rss="$work/rss.csv"
echo "t_s,rss_kb" > "$rss"
echo "soak: $minutes min of real-time replay ($passes passes of the drive) -> $run"
"$bin" replay --realtime --loop "$passes" --video "$drive/live/video.mp4" \
  --frames-csv "$drive/live/frame_times.csv" --poses "$drive/live/gps.csv" --imu "$drive/live/imu.csv" \
  --db-dir "$drive/db" --fov 75 --out "$run" --no-progress > "$work/replay.log" 2>&1 &
pid=$!
start=$(date +%s)
while kill -0 "$pid" 2> /dev/null; do
  kb=$(awk '/^VmRSS:/ {print $2}' "/proc/$pid/status" 2> /dev/null || true)
  [ -n "$kb" ] && echo "$(($(date +%s) - start)),$kb" >> "$rss"
  sleep 5
done
if ! wait "$pid"; then
  echo "soak: the replay failed; see $work/replay.log" >&2
  tail -5 "$work/replay.log" >&2
  exit 1
fi
/usr/bin/python3 - "$run/frames.jsonl" "$rss" "$minutes" <<'PY'
import csv, json, sys
frames, rss_csv, minutes = sys.argv[1], sys.argv[2], int(sys.argv[3])
window = min(300.0, minutes * 60 / 4.0)  # 5 minutes of 30; a quarter of a short run
lat = []  # (media time, end-to-end ms) of the frames drawn
for line in open(frames):
    j = json.loads(line)
    e2e = (j.get("latency_ms") or {}).get("end_to_end")
    if j.get("status") == "processed" and e2e is not None:
        lat.append((j["t_s"], e2e))
rss = [(float(r["t_s"]), float(r["rss_kb"]) / 1024) for r in csv.DictReader(open(rss_csv))]
if not lat or not rss:
    sys.exit("soak: no frames or no memory samples")
def p99(v):
    v = sorted(v)
    return v[min(len(v) - 1, int(0.99 * len(v)))]
def median(v):
    v = sorted(v)
    return v[len(v) // 2]
t0, t1 = lat[0][0], lat[-1][0]
r0, r1 = rss[0][0], rss[-1][0]
first = [e for t, e in lat if t - t0 < window]
last = [e for t, e in lat if t1 - t < window]
# Memory: the first window after the start-up (the first 30 s fill the view cache and the pools).
mem_first = [m for t, m in rss if 30 <= t - r0 < 30 + window] or [m for t, m in rss if t - r0 < window]
mem_last = [m for t, m in rss if r1 - t < window]
rows = [("frames drawn", len(first), len(last)),
        ("end-to-end p99 (ms)", p99(first), p99(last)),
        ("RSS median (MB)", median(mem_first), median(mem_last))]
print("soak: %d min, %d frames drawn in all; first and last %.0f s:" % (minutes, len(lat), window))
ok = True
for name, a, b in rows:
    if isinstance(a, int):
        print("  %-22s %10d %10d" % (name, a, b))
        continue
    within = abs(b - a) <= 0.10 * a
    ok = ok and within
    print("  %-22s %10.1f %10.1f   %s" % (name, a, b, "within 10 %" if within else "NOT within 10 %"))
sys.exit(0 if ok else 1)
PY
