#!/usr/bin/env bash
# Fuzzes every reader of outside data (fuzz/readers/*.cpp: pose and IMU logs, the comma2k19 and GoPro
# converters, frame-time CSVs, an image folder's times, a database's poses.csv, config YAML and --set, the
# JSONL files `safedrive eval` reads back, image headers) for SECONDS each (default 60), one after the other,
# with libFuzzer from Debian's clang, ASan and UBSan, in build/fuzz (its own build tree: configure preset
# "fuzz"). Seeds: fuzz/corpus/NAME/ (read only); what libFuzzer adds goes to build/fuzz/corpus/NAME/, crashes
# to build/fuzz/artifacts/. A crash's input, once fixed, belongs in fuzz/regressions/NAME/ (the normal suite
# feeds it to the reader: tests/test_fuzz_regressions.cpp). Exit status 1 if any target found something.
#   tools/fuzz.sh [SECONDS] [NAME...]
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
seconds="${1:-60}"
shift || true
bash tools/bootstrap.sh --fuzz
cmake --preset fuzz -DSAFEDRIVE_FUZZ_SECONDS="$seconds" > /dev/null
names=("$@")
if ((${#names[@]} == 0)); then
  for f in fuzz/readers/*.cpp; do names+=("$(basename "$f" .cpp)"); done
fi
targets=()
for n in "${names[@]}"; do targets+=("fuzz_$n"); done
cmake --build --preset fuzz -j"$(nproc)" --target "${targets[@]}"
regex="^($(IFS='|'; echo "${targets[*]}"))\$"
start=$(date +%s)
status=0
# One at a time (each target is one process on one core; two would halve each other's executions).
ctest --preset fuzz -R "$regex" || status=$?
echo "fuzz.sh: ${#targets[@]} targets, ${seconds} s each, all in $(($(date +%s) - start)) s"
for n in "${names[@]}"; do
  printf '  %-24s seeds %3d  corpus now %4d\n' "$n" "$(ls fuzz/corpus/"$n" 2>/dev/null | wc -l)" \
    "$(( $(ls build/fuzz/corpus/"$n" 2>/dev/null | wc -l) + $(ls fuzz/corpus/"$n" 2>/dev/null | wc -l) ))"
done
exit "$status"
