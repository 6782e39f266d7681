#!/usr/bin/env bash
# Builds oneTBB with ThreadSanitizer for the tsan preset, from the Debian source package of the libtbb12
# that is installed (same version, same ABI), into PREFIX (default /opt/tbb-tsan). Idempotent.
#   tools/build_tbb_tsan.sh [PREFIX]
#   cmake --preset tsan -DSAFEDRIVE_WERROR=ON -DTBB_DIR=PREFIX/lib/cmake/TBB
# Why: Debian's libtbb is not instrumented, so TSan cannot see the synchronisation inside it and reports every
# hand-over between flow-graph nodes or parallel_for tasks as a data race. Executables of the tsan build load
# PREFIX/lib/libtbb.so.12 first (build RUNPATH), and OpenCV, which links libtbb.so.12 too, shares it.
# Needs dpkg-dev (build-essential), cmake, ninja and the network access of apt; the apt sources of the
# machine are reused as deb-src entries in a private list, the system's apt state is left alone.
set -euo pipefail
prefix="${1:-/opt/tbb-tsan}"
if [ -f "$prefix/lib/cmake/TBB/TBBConfig.cmake" ]; then
  echo "build_tbb_tsan: $prefix already has an instrumented oneTBB"
  exit 0
fi
version="$(dpkg-query -W -f='${source:Version}' libtbb12)"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
mkdir -p "$work/sources" "$work/lists/partial"
for f in /etc/apt/sources.list.d/*.sources; do
  [ -f "$f" ] && sed 's/^Types:.*/Types: deb-src/' "$f" > "$work/sources/$(basename "$f")"
done
if [ -f /etc/apt/sources.list ]; then
  sed -n 's/^deb \(.*\)/deb-src \1/p' /etc/apt/sources.list > "$work/sources/from-sources-list.list"
fi
apt_opts=(-o "Dir::Etc::SourceList=/dev/null" -o "Dir::Etc::SourceParts=$work/sources"
          -o "Dir::State::Lists=$work/lists")
apt-get "${apt_opts[@]}" update -qq
(cd "$work" && apt-get "${apt_opts[@]}" source --download-only "onetbb=$version" &&
  dpkg-source -x onetbb_*.dsc src > /dev/null)
cmake -S "$work/src" -B "$work/build" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DTBB_SANITIZE=thread \
  -DTBB_TEST=OFF -DTBB_EXAMPLES=OFF -DTBBMALLOC_BUILD=OFF -DTBB_STRICT=OFF -DCMAKE_INSTALL_PREFIX="$prefix"
cmake --build "$work/build" -j"$(nproc)"
cmake --install "$work/build" > /dev/null
echo "build_tbb_tsan: oneTBB $version with ThreadSanitizer in $prefix"
