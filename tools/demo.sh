#!/usr/bin/env bash
# Sets everything up and runs SafeDrive's main job: `safedrive demo` synthesizes a street drive with worn-out
# lane paint (cached after the first run), replays it through the real-time pipeline against the clear database
# drive, scores the projected lanes against the exact truth and prints accuracy and latency.
# Extra arguments go to `safedrive demo` (e.g. --realtime, --scenario snow, --out DIR).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
bash tools/bootstrap.sh
exec build/release/safedrive demo "$@"
