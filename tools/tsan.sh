#!/usr/bin/env bash
# Runs the concurrent code's tests (label "tsan") under ThreadSanitizer. Builds an instrumented oneTBB once
# (tools/build_tbb_tsan.sh: Debian's libtbb is not instrumented, so TSan would report every task hand-over),
# then configures the tsan preset against it, builds only safedrive and the tests of the label (the list
# SAFEDRIVE_TSAN_TESTS in tests/CMakeLists.txt) and runs `ctest --preset tsan`.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
bash tools/bootstrap.sh --deps
prefix=/opt/tbb-tsan
bash tools/build_tbb_tsan.sh "$prefix"
cmake --preset tsan -DSAFEDRIVE_WERROR=ON -DTBB_DIR="$prefix/lib/cmake/TBB" > /dev/null
tests="$(sed -n 's/^set(SAFEDRIVE_TSAN_TESTS \(.*\))$/\1/p' tests/CMakeLists.txt)"
[ -n "$tests" ] || { echo "tsan.sh: no SAFEDRIVE_TSAN_TESTS in tests/CMakeLists.txt" >&2; exit 1; }
# shellcheck disable=SC2086 # the list is words
cmake --build --preset tsan -j"$(nproc)" --target safedrive $tests
ctest --preset tsan -j"$(nproc)"
