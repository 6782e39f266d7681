#!/usr/bin/env bash
# Sets up a fresh Debian 12 machine (as root) for SafeDrive and builds it.
# Idempotent: re-running only installs what is missing and rebuilds what changed.
#   tools/bootstrap.sh            install packages, configure and build (Release)
#   tools/bootstrap.sh --deps     install packages only
#   tools/bootstrap.sh --fuzz     install packages only, with Debian's clang and its libFuzzer runtime (tools/fuzz.sh)
# Environment: SAFEDRIVE_PRESET (default: release), SAFEDRIVE_WERROR=ON for warnings as errors.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$here"

packages=(
  build-essential cmake ninja-build pkg-config ccache git lld
  libopencv-dev libtbb-dev libeigen3-dev libconcurrentqueue-dev
  libgeographiclib-dev doctest-dev libsqlite3-dev libcurl4-openssl-dev libssl-dev
  libv4l-dev libgps-dev libcli11-dev nlohmann-json3-dev
  # --display: the window (OpenCV highgui), xcb to probe the X server first, Xvfb for tests/test_display.cpp
  libopencv-highgui-dev libxcb1-dev xvfb
  gpsd gpsd-clients
  python3 python3-matplotlib python3-numpy ffmpeg bc
)
# Fuzzing (tools/fuzz.sh): clang 14 with libFuzzer and the sanitizer runtimes (libclang-rt-14-dev), and
# llvm-symbolizer (llvm) for readable stacks in its reports.
[ "${1:-}" = "--fuzz" ] && packages+=(clang libclang-rt-14-dev llvm)

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((${#missing[@]})); then
  if [ "$(id -u)" -ne 0 ]; then
    echo "bootstrap: missing packages (${missing[*]}); run as root to install them" >&2
    exit 1
  fi
  echo "bootstrap: installing ${missing[*]}"
  export DEBIAN_FRONTEND=noninteractive
  apt-get update
  apt-get install -y --no-install-recommends "${missing[@]}"
else
  echo "bootstrap: all packages present"
fi

[ "${1:-}" = "--deps" ] || [ "${1:-}" = "--fuzz" ] && exit 0

preset="${SAFEDRIVE_PRESET:-release}"
# Only pass SAFEDRIVE_WERROR when it is set, so that the demo after the tests does not flip the compile flags
# (and rebuild everything); a new build tree starts with it OFF.
werror=()
[ -n "${SAFEDRIVE_WERROR:-}" ] && werror=(-DSAFEDRIVE_WERROR="$SAFEDRIVE_WERROR")
cmake --preset "$preset" "${werror[@]}"
cmake --build --preset "$preset" -j"$(nproc)"
