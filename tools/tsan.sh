#!/usr/bin/env bash
# Runs the concurrent code's tests (label "tsan") under ThreadSanitizer. Builds an instrumented oneTBB once
# (tools/build_tbb_tsan.sh: Debian's libtbb is not instrumented, so TSan would report every task hand-over),
# then configures and builds the tsan preset against it and runs `ctest --preset tsan`.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
bash tools/bootstrap.sh --deps
prefix=/opt/tbb-tsan
bash tools/build_tbb_tsan.sh "$prefix"
cmake --preset tsan -DSAFEDRIVE_WERROR=ON -DTBB_DIR="$prefix/lib/cmake/TBB"
cmake --build --preset tsan -j"$(nproc)"
ctest --preset tsan -j"$(nproc)"
