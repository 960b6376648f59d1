#!/usr/bin/env bash
# Fuzz the untrusted-input parsers with cargo-fuzz (libFuzzer).
#
#   scripts/fuzz.sh [seconds-per-target] [target...]
#
# Installs cargo-fuzz when missing, builds the targets of fuzz/ (release,
# debug assertions on so integer overflow is a crash), runs each for the
# given time (default 60 s) on its corpus fuzz/corpus/<target> (seeded with
# the committed seed-* files; new inputs stay local), and prints a table of
# executions, corpus size and crashes. Crash, timeout and OOM inputs land in
# fuzz/artifacts/<target>/; reproduce one with
#   cargo fuzz run <target> fuzz/artifacts/<target>/<file>
# and turn it into a regression test in the parser's crate.
#
# Environment: FUZZ_SANITIZER (default none: the code is safe Rust, what we
# look for is panics, overflow, unbounded allocation and hangs; `address`
# works too), FUZZ_TARGET_DIR (default fuzz/target), FUZZ_JOBS (cargo -j),
# FUZZ_RSS_MB (2048), FUZZ_TIMEOUT (10 s per input), FUZZ_MAX_LEN (libFuzzer
# -max_len, default 65536).
# The toolchain may be stable: cargo-fuzz's -Z flags are enabled with
# RUSTC_BOOTSTRAP=1.
set -uo pipefail
cd "$(dirname "$0")/.."

secs="${1:-60}"
shift || true
all=(y4m frame_archive bvh asf_amc skeleton_json keypoints_json traffic_annotations traffic_scenario camera_path job_params tus_metadata)
if [ "$#" -gt 0 ]; then targets=("$@"); else targets=("${all[@]}"); fi

export RUSTC_BOOTSTRAP=1
if ! cargo fuzz --version >/dev/null 2>&1; then
  echo "== installing cargo-fuzz"
  cargo install cargo-fuzz --locked || exit 1
fi

sanitizer="${FUZZ_SANITIZER:-none}"
tdir="${FUZZ_TARGET_DIR:-fuzz/target}"
common=(--fuzz-dir fuzz --sanitizer "$sanitizer" --debug-assertions --target-dir "$tdir")
[ -n "${FUZZ_JOBS:-}" ] && common+=(--jobs "$FUZZ_JOBS")

echo "== building ${targets[*]} (sanitizer $sanitizer)"
for t in "${targets[@]}"; do
  cargo fuzz build "${common[@]}" "$t" || exit 1
done

logdir=fuzz/artifacts/logs
mkdir -p "$logdir"
rows=()
status=0
for t in "${targets[@]}"; do
  corpus="fuzz/corpus/$t"
  art="fuzz/artifacts/$t"
  mkdir -p "$corpus" "$art"
  before=$(find "$art" -maxdepth 1 -type f | wc -l)
  echo "== $t: ${secs}s"
  start=$(date +%s)
  cargo fuzz run "${common[@]}" "$t" "$corpus" -- \
    -max_total_time="$secs" -rss_limit_mb="${FUZZ_RSS_MB:-2048}" -timeout="${FUZZ_TIMEOUT:-10}" \
    -max_len="${FUZZ_MAX_LEN:-65536}" -print_final_stats=1 -artifact_prefix="$art/" \
    >"$logdir/$t.log" 2>&1
  rc=$?
  elapsed=$(( $(date +%s) - start ))
  execs=$(grep -a 'stat::number_of_executed_units' "$logdir/$t.log" | tail -1 | awk '{print $2}')
  [ -z "$execs" ] && execs=$(grep -aoE '^#[0-9]+' "$logdir/$t.log" | tail -1 | tr -d '#')
  size=$(find "$corpus" -maxdepth 1 -type f | wc -l)
  after=$(find "$art" -maxdepth 1 -type f | wc -l)
  found=$(( after - before ))
  if [ "$rc" -ne 0 ] || [ "$found" -gt 0 ]; then
    status=1
    grep -aE 'panicked|ERROR: libFuzzer|SUMMARY' "$logdir/$t.log" | head -3 | sed 's/^/   /'
  fi
  rows+=("$(printf '%-20s %12s %8s %8s %6ss' "$t" "${execs:-?}" "$size" "$found" "$elapsed")")
done

echo
printf '%-20s %12s %8s %8s %7s\n' target executions corpus crashes time
for r in "${rows[@]}"; do echo "$r"; done
echo "(logs in $logdir; crash/timeout/oom inputs in fuzz/artifacts/<target>/)"
exit "$status"
