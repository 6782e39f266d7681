#!/usr/bin/env bash
# Sets everything up (packages, Release build with warnings as errors) and runs the whole test suite.
# Long runs (label "long") are left out; run them with: ctest --test-dir build/release -L long
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
SAFEDRIVE_WERROR=ON bash tools/bootstrap.sh
ctest --preset release -j"$(nproc)"
