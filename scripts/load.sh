#!/usr/bin/env bash
# Load test: a release `vsynth serve` on loopback under 200 polling clients,
# 20 uploading clients and CPU jobs on every worker, for a bounded time
# (default 600 s), then the service suite's other measurements. Prints the
# JSON metrics (status_p50/p99/p999_ms, errors_5xx, rss_growth_mb_per_h, ...).
#
#   scripts/load.sh [seconds]
set -euo pipefail
cd "$(dirname "$0")/.."
secs="${1:-600}"
cargo build --release --quiet
exec target/release/vsynth bench service --json --load-secs "$secs"
