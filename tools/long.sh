#!/usr/bin/env bash
# Runs the long tests (ctest label "long": tests/test_long_*.cpp, left out of tools/test.sh and CI) and prints
# each test's time, so that the README's long figures can be reproduced. Builds only what they need.
#   tools/long.sh [extra ctest arguments, e.g. -R synth]
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
bash tools/bootstrap.sh --deps
werror=()
[ -n "${SAFEDRIVE_WERROR:-}" ] && werror=(-DSAFEDRIVE_WERROR="$SAFEDRIVE_WERROR")
cmake --preset release "${werror[@]}" > /dev/null
targets=(safedrive)
for f in tests/test_long_*.cpp; do targets+=("$(basename "$f" .cpp)"); done
cmake --build --preset release -j"$(nproc)" --target "${targets[@]}"
# One at a time: their times are the figures, and two long runs on two cores would slow each other down.
start=$(date +%s)
status=0
ctest --test-dir build/release -L long --output-on-failure "$@" | tee build/release/long.log || status=$?
echo "long.sh: each test's time is above (also in build/release/long.log); all in $(($(date +%s) - start)) s"
exit "$status"
