#!/usr/bin/env bash
# SPDX-License-Identifier: MIT
# SPDX-FileCopyrightText: libsnow developers
# End-to-end throughput of snow_run on the shared KITTI tracking frames (docs/benchmarks.md,
# "snow_run end to end"): runs the whole sequence ${SNOW_BENCH_REPEATS:-3} times with the given extra
# snow_run options and prints, per run, the wall-clock frames/s of the pipeline stages and of the
# whole frame loop (from run_report.json), the process CPU time per frame, the per-stage means and
# the peak RSS.
# Usage: scripts/bench-snow-run.sh [snow_run options, e.g. --set segmenter.default.refinement=watershed]
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bin="${SNOW_BUILD_DIR:-$root/build}/bin/snow_run"
data="${SNOW_DATA_DIR:-$root/../shared/data}/kitti-tracking-2011_09_26"
[[ -x "$bin" ]] || { echo "bench-snow-run: $bin not built (scripts/build.sh)" >&2; exit 2; }
command -v jq >/dev/null || { echo "bench-snow-run: jq not found (scripts/install-deps.sh installs it)" >&2; exit 2; }
[[ -d "$data" ]] || { echo "bench-snow-run: $data not found (set SNOW_DATA_DIR)" >&2; exit 2; }
out="$(mktemp -d)"
trap 'rm -rf "$out"' EXIT
echo "uptime: $(uptime)"
for run in $(seq 1 "${SNOW_BENCH_REPEATS:-3}"); do
  /usr/bin/time -f "%U %S %M" -o "$out/time.txt" "$bin" --dataloader kitti_tracking --sequence 0000 "$data" \
    --config "$root/configs/kitti.json" --output "$out/run" --quiet "$@"
  read -r user sys_s rss_kb < <(tail -n 1 "$out/time.txt")
  jq -r --arg run "$run" --arg user "$user" --arg sys "$sys_s" --arg rss "$rss_kb" '
    .frames_processed as $n
    | "run \($run): \($n) frames, pipeline \(.frames_per_second * 100 | round / 100) frames/s, "
      + "end to end \(.wall_frames_per_second * 100 | round / 100) frames/s (wall, incl. reading and per-frame outputs), "
      + "process CPU \(1000 * (($user | tonumber) + ($sys | tonumber)) / $n | round) ms/frame, "
      + "peak RSS \(($rss | tonumber) / 1024 | floor) MiB",
      "  mean per frame, ms: "
      + ([.mean_stage_times | to_entries[] | "\(.key | rtrimstr("_s")) \(.value * 10000 | round / 10)"] | join(", "))
  ' "$out/run/run_report.json"
done
echo "uptime: $(uptime)"
