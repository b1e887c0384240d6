#!/usr/bin/env bash
# Configures and builds erpo into build/ (or $ERPO_BUILD_DIR). Extra arguments are build targets.
# Used by the README's two commands, so both build the same way.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
"$root/deploy/setup.sh"
build_dir=${ERPO_BUILD_DIR:-$root/build}
build_type=${ERPO_BUILD_TYPE:-RelWithDebInfo}
if [ ! -f "$build_dir/build.ninja" ]; then
  # CXXFLAGS and LDFLAGS from the environment reach the first configure (tests/sanitizers).
  cmake -S "$root" -B "$build_dir" -G Ninja -DCMAKE_BUILD_TYPE="$build_type" >/dev/null
fi
targets=()
for t in "$@"; do targets+=(--target "$t"); done
cmake --build "$build_dir" "${targets[@]}" -- -j"$(nproc)"
