#!/usr/bin/env bash
# Runs the concurrent code's tests (label "tsan") under ThreadSanitizer. Builds an instrumented oneTBB once
# (tools/build_tbb_tsan.sh: Debian's libtbb is not instrumented, so TSan would report every task hand-over),
# then configures the tsan preset against it, builds only safedrive and the tests of the label (target
# safedrive_tsan_tests: the list SAFEDRIVE_TSAN_TESTS in tests/CMakeLists.txt) and runs `ctest --preset tsan`.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
bash tools/bootstrap.sh --deps
prefix=/opt/tbb-tsan
bash tools/build_tbb_tsan.sh "$prefix"
cmake --preset tsan -DSAFEDRIVE_WERROR=ON -DTBB_DIR="$prefix/lib/cmake/TBB" > /dev/null
# safedrive_tsan_tests (tests/CMakeLists.txt): safedrive and the tests of SAFEDRIVE_TSAN_TESTS.
cmake --build --preset tsan -j"$(nproc)" --target safedrive_tsan_tests
ctest --preset tsan -j"$(nproc)"
