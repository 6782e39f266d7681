#!/usr/bin/env bash
# Sets everything up and runs SafeDrive's main job on real data from ../shared/data:
# a database of frames from an earlier pass (every 10th frame of Udacity's solidWhiteRight drive) and a live
# frame between them whose road is blacked out; `safedrive align` finds the best database view, aligns it and
# projects its lane markers into the live frame. Outputs land in out/demo/ (overlay.png, difference.png,
# lane_mask.png, result.json).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
bash tools/bootstrap.sh
video=../shared/data/udacity-lanelines/test_videos/solidWhiteRight.mp4
[ -f "$video" ] || { echo "demo: missing $video (../shared/data must be beside the project)" >&2; exit 1; }
out=out/demo
rm -rf "$out" && mkdir -p "$out/db"
echo "file,lat,lon,heading,pitch,fov" > "$out/db/poses.csv"
for i in 30 40 50 60; do
  ffmpeg -loglevel error -y -i "$video" -vf "select=eq(n\,$i)" -frames:v 1 "$out/db/f$i.png"
  printf 'f%d.png,%.9f,-93.270500000,0,0,54\n' "$i" "$(echo "44.9745 + $i / 111132" | bc -l)" >> "$out/db/poses.csv"
done
# The live frame: 5 frames (about 5 m) after f40, road painted black as in the paper's evaluation 1.
ffmpeg -loglevel error -y -i "$video" -vf "select=eq(n\,45),drawbox=x=0:y=330:w=960:h=210:color=black:t=fill" \
  -frames:v 1 "$out/live.png"
guess_lat=$(printf '%.9f' "$(echo "44.9745 + 45 / 111132" | bc -l)")
build/release/safedrive align --live "$out/live.png" --db-dir "$out/db" --guess "$guess_lat,-93.2705,0,0" --fov 54 \
  --config config/default.yaml --out "$out"
echo "demo: open $out/overlay.png (lanes projected from the database) and $out/difference.png"
