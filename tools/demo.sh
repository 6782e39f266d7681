#!/usr/bin/env bash
# Sets everything up and runs SafeDrive's main job: `safedrive demo` synthesizes a street drive with worn-out
# lane paint (cached after the first run), replays it through the real-time pipeline against the clear database
# drive, scores the projected lanes against the exact truth and prints accuracy and latency.
# Builds only the safedrive program (not the tests and benchmarks: tools/test.sh builds those).
# Extra arguments go to `safedrive demo` (e.g. --realtime, --scenario snow). Outputs: out/demo/.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
bash tools/bootstrap.sh --deps
# Configure as tools/bootstrap.sh does: SAFEDRIVE_WERROR only when set, so that a build tree the tests made
# keeps its flags (and is not rebuilt).
werror=()
[ -n "${SAFEDRIVE_WERROR:-}" ] && werror=(-DSAFEDRIVE_WERROR="$SAFEDRIVE_WERROR")
cmake --preset release "${werror[@]}" > /dev/null
cmake --build --preset release -j"$(nproc)" --target safedrive
out=out/demo
build/release/safedrive demo --out "$out" "$@"
# Latency over time and its histogram (Debian's python3 has matplotlib; a pyenv python3 on PATH may not).
/usr/bin/python3 tools/plot_latency.py "$out/frames.jsonl" --out-dir "$out"
echo "demo: open $out/overlay.mp4, $out/contact_sheet.png, $out/latency_over_time.png"
