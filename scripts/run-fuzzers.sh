#!/usr/bin/env bash
# SPDX-License-Identifier: MIT
# SPDX-FileCopyrightText: libsnow developers
# Builds the libFuzzer drivers with clang + ASan + UBSan into build-fuzz/ and runs each for
# ${SNOW_FUZZ_SECONDS:-60} seconds (${SNOW_FUZZ_JOBS:-2} at a time) on its seed corpus (tests/fuzz/corpus/<driver>/ plus files made
# from the shared data when present). Findings are written to build-fuzz/findings/ and fail the run.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${SNOW_FUZZ_BUILD_DIR:-$root/build-fuzz}"
seconds="${SNOW_FUZZ_SECONDS:-60}"
"$root/scripts/install-deps.sh"
if command -v ccache >/dev/null && [[ -z "${CMAKE_CXX_COMPILER_LAUNCHER:-}" ]]; then
  export CMAKE_CXX_COMPILER_LAUNCHER=ccache CMAKE_C_COMPILER_LAUNCHER=ccache
  export CCACHE_BASEDIR="${CCACHE_BASEDIR:-$root}"
fi
if [[ ! -f "$build/CMakeCache.txt" ]]; then
  CC=clang CXX=clang++ cmake -S "$root" -B "$build" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DSNOW_FUZZ=ON \
    "-DCMAKE_CXX_FLAGS_RELWITHDEBINFO=-O1 -g1 -DNDEBUG" \
    -DSNOW_BUILD_TESTS=OFF -DSNOW_BUILD_APPS=OFF -DSNOW_BUILD_BENCHMARKS=OFF \
    -DSNOW_WITH_ONNXRUNTIME=OFF >/dev/null
fi
cmake --build "$build" -j"${SNOW_JOBS:-2}"
export ASAN_OPTIONS=detect_leaks=0:allocator_may_return_null=1
export UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
mkdir -p "$build/findings"
: >"$build/summary.txt"
shopt -s nullglob
# One driver: seeds its corpus, runs it, and leaves "<name> <seconds>s <executions>" in
# $build/<name>.summary on a clean run (nothing on a finding). Prints its own result lines.
run_driver() {
  local driver="$1" name corpus shared started last
  name="$(basename "$driver")"
  corpus="$build/corpus/$name"
  rm -f "$build/$name.summary"
  mkdir -p "$corpus"
  if [[ -d "$root/tests/fuzz/corpus/$name" ]]; then cp -n "$root/tests/fuzz/corpus/$name"/* "$corpus"/ 2>/dev/null || true; fi
  # Seeds from the shared real data, when present (never committed: third-party data).
  shared="${SNOW_DATA_DIR:-$root/../shared/data}"
  case "$name" in
    fuzz_kitti_calib)
      cp -n "$shared/kitti-odometry/sequences/00/calib.txt" "$corpus/odometry_calib.txt" 2>/dev/null || true
      cp -n "$shared/kitti-tracking-2011_09_26/training/calib/0000.txt" "$corpus/tracking_calib.txt" 2>/dev/null || true ;;
    fuzz_kitti_sequence)
      # Layout byte 1 (tracking) + the real tracking calibration.
      if [[ -f "$shared/kitti-tracking-2011_09_26/training/calib/0000.txt" && ! -f "$corpus/tracking_real" ]]; then
        { printf '\001'; cat "$shared/kitti-tracking-2011_09_26/training/calib/0000.txt"; } >"$corpus/tracking_real"
      fi ;;
    fuzz_poses) cp -n "$shared/kitti-odometry/poses/00.txt" "$corpus/poses_00.txt" 2>/dev/null || true ;;
    fuzz_nuscenes_info) cp -n "$shared/nuscenes-sample/info.json" "$corpus/info.json" 2>/dev/null || true ;;
  esac
  echo "fuzz: $name for ${seconds}s"
  started=$(date +%s)
  # A fixed seed (SNOW_FUZZ_SEED, default 1; 0 = libFuzzer picks one) makes a run replay the same
  # mutation sequence from the same corpus: a CI finding can be replayed, and runs on machines of
  # similar speed cover the same inputs.
  if ! "$driver" -seed="${SNOW_FUZZ_SEED:-1}" -max_total_time="$seconds" -rss_limit_mb=2048 -timeout=10 \
       -max_len=1048576 \
       -artifact_prefix="$build/findings/$name-" "$corpus" >"$build/$name.log" 2>&1; then
    { echo "fuzz: $name FOUND A PROBLEM (see $build/$name.log and $build/findings/)"
      tail -n 40 "$build/$name.log"; } >&2
    return 1
  fi
  # "#<executions> DONE cov: ... exec/s: ..." is libFuzzer's last line of a clean run.
  last="$(grep -E "^#[0-9]+.*(DONE|pulse)" "$build/$name.log" | tail -n 1 || true)"
  echo "fuzz: $name clean in $(( $(date +%s) - started ))s: $last"
  echo "$name $(( $(date +%s) - started ))s ${last%% *}" >"$build/$name.summary"
}
# The drivers run ${SNOW_FUZZ_JOBS:-2} at a time (each libFuzzer process is single-threaded).
jobs_max="${SNOW_FUZZ_JOBS:-2}"
status=0
drivers=("$build"/fuzz/fuzz_*)
running=0
for driver in "${drivers[@]}"; do
  if ((running >= jobs_max)); then
    wait -n || status=1
    running=$((running - 1))
  fi
  run_driver "$driver" &
  running=$((running + 1))
done
while ((running > 0)); do
  wait -n || status=1
  running=$((running - 1))
done
for driver in "${drivers[@]}"; do
  name="$(basename "$driver")"
  if [[ -f "$build/$name.summary" ]]; then cat "$build/$name.summary" >>"$build/summary.txt"; else status=1; fi
done
if [[ $status -eq 0 ]]; then
  echo "fuzz: all drivers clean (${seconds}s each); executions per driver in $build/summary.txt"
fi
exit $status
