#!/usr/bin/env bash
# Before/after MP4s of the augmented panoramic video (issue #19): the whole
# augmented mosaic per frame without eq. 4.25 and seam blending ("before")
# and with them ("after"), from the procedural panning scene with dynamic
# texture and, when ../shared/data is present, from real footage (a pan made
# by sweeping a crop window across a static-camera clip, registered for real).
#
# Usage: scripts/augment_before_after.sh [OUT_DIR] [REAL_VIDEO]
#   OUT_DIR     default target/augment_before_after (not committed)
#   REAL_VIDEO  default ../shared/data/video/traffic_overpass.avi next to the
#               repository (skipped with a notice when absent)
#   AB_FRAMES / AB_START choose the stretch of the real clip (default 160 / 0).
#   AB_PROFILE  cargo profile (default dev, whose dependencies the worktrees
#               have prebuilt; release is faster to run but builds them anew).
#
# Writes OUT_DIR/dynamic_pan_{before,after}.mp4 and OUT_DIR/real_{before,after}.mp4
# and prints one JSON line per clip (mean frame-to-frame change of the filled
# pixels before/after, mosaic size). Needs ffmpeg for the MP4s.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
out="${1:-$root/target/augment_before_after}"
real="${2:-$root/../shared/data/video/traffic_overpass.avi}"
mkdir -p "$out"
args=("$out")
if [ -f "$real" ]; then
  args+=("$real")
else
  echo "notice: $real not found: real-footage pair skipped" >&2
  if [ "${VSYNTH_REQUIRE_ALL:-}" = "1" ]; then
    echo "VSYNTH_REQUIRE_ALL=1: the real-footage pair is required" >&2
    exit 1
  fi
fi
cd "$root"
cargo run --profile "${AB_PROFILE:-dev}" -q -p vsynth-bench --example augment_before_after -- "${args[@]}"
ls -l "$out"/*.mp4
