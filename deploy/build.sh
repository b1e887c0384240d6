#!/usr/bin/env bash
# Configures and builds erpo into build/ (or $ERPO_BUILD_DIR). Extra arguments are build targets.
# Used by the README's two commands, so both build the same way.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
"$root/deploy/setup.sh"
build_dir=${ERPO_BUILD_DIR:-$root/build}
build_type=${ERPO_BUILD_TYPE:-RelWithDebInfo}
if [ ! -f "$build_dir/build.ninja" ]; then
  # ERPO_CMAKE_ARGS: extra configure arguments (the sanitizer script uses them).
  # shellcheck disable=SC2086
  cmake -S "$root" -B "$build_dir" -G Ninja -DCMAKE_BUILD_TYPE="$build_type" ${ERPO_CMAKE_ARGS:-} >/dev/null
fi
targets=()
for t in "$@"; do targets+=(--target "$t"); done
cmake --build "$build_dir" "${targets[@]}" -- -j"$(nproc)"
