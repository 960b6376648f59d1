#!/usr/bin/env bash
# Contract test: schemathesis (PyPI) against a real `vsynth serve` on loopback,
# every operation of openapi/openapi.json with a valid key, stateful links
# where the spec has them. Bounded by --max-time. Exit status is schemathesis'.
# Checks: all but positive_data_acceptance and negative_data_rejection, which
# assume the schema captures every semantic rule (it cannot say "this body is
# a decodable video" or "this kind needs a video input"); no 5xx, conforming
# status codes, content types, headers and bodies are what must hold.
# GET /v1/events is an endless event stream (tested in tests/studio.rs), not a
# request with a response to check, so it is left out.
# missing_required_header is off too: tus 1.0 requires 412 for a missing
# Tus-Resumable (the only required headers the spec declares are tus ones).
#
#   scripts/contract.sh [seconds] [vsynth-binary]
set -euo pipefail
cd "$(dirname "$0")/.."
secs="${1:-120}"
exe="${2:-target/debug/vsynth}"
if ! command -v schemathesis >/dev/null 2>&1; then
  python3 -m pip install -q "schemathesis==4.32.5"
fi
work=$(mktemp -d)
trap 'kill "$pid" 2>/dev/null || true; wait "$pid" 2>/dev/null || true; rm -rf "$work"' EXIT
VSYNTH_BOOTSTRAP_KEY="vsk_contract_$(od -An -N16 -tx1 /dev/urandom | tr -d ' \n')" \
  "$exe" serve --bind 127.0.0.1:0 --data-dir "$work/data" --workers 1 >"$work/out.log" 2>"$work/err.log" &
pid=$!
for _ in $(seq 1 200); do
  grep -q 'listening on' "$work/out.log" 2>/dev/null && break
  sleep 0.1
done
url=$(grep -o 'http://[0-9.:]*' "$work/out.log" | head -1)
key=$(cat "$work/data/bootstrap-key")
echo "== schemathesis against $url for ${secs}s"
set +e
PYTHONPATH="scripts${PYTHONPATH:+:$PYTHONPATH}" SCHEMATHESIS_HOOKS=schemathesis_hooks \
schemathesis run openapi/openapi.json --url "$url" \
  -H "Authorization: Bearer $key" \
  --checks all \
  --exclude-path /v1/events \
  --exclude-checks positive_data_acceptance,negative_data_rejection,missing_required_header \
  --max-time "$secs" \
  --request-timeout 30 \
  --suppress-health-check all \
  --report junit --report-dir "${CONTRACT_REPORT_DIR:-target/contract}" \
  --seed "${CONTRACT_SEED:-20261212}"
status=$?
set -e
if grep -q 'panicked' "$work/err.log"; then
  echo "server panicked:"; grep -A3 panicked "$work/err.log"; status=1
fi
exit $status
