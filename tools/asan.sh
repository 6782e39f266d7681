#!/usr/bin/env bash
# Runs the whole test suite (all but the labels "long" and "fuzz", as the release preset) under AddressSanitizer
# and UndefinedBehaviorSanitizer: `ctest --preset asan` with ASAN_OPTIONS=halt_on_error=1:detect_leaks=1 and
# UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1 (suppressions: tests/ubsan.supp); the asan preset compiles with -fno-sanitize-recover=all, so
# any undefined behaviour ends the process with a non-zero status. Leak suppressions (third-party code only):
# tests/lsan.supp. Builds only safedrive and the test executables (not the benchmarks).
#   tools/asan.sh [extra ctest arguments, e.g. -R pose]
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
bash tools/bootstrap.sh --deps
cmake --preset asan -DSAFEDRIVE_WERROR=ON > /dev/null
targets=(safedrive)
for f in tests/test_*.cpp; do
  n="$(basename "$f" .cpp)"
  case "$n" in test_main | test_support) ;; *) targets+=("$n") ;; esac
done
cmake --build --preset asan -j"$(nproc)" --target "${targets[@]}"
ctest --preset asan -j"$(nproc)" "$@"
