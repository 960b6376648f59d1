#!/usr/bin/env bash
# Start an S3-compatible test server (moto, from PyPI) on loopback with an
# empty bucket, and print the environment a vsynth process needs to use it.
# Usage: scripts/s3.sh [port] [bucket]     (start; the server's pid goes to /tmp/vsynth-moto-<port>.pid)
#        scripts/s3.sh stop [port]          (stop the server this script started)
set -euo pipefail
if [ "${1:-}" = "stop" ]; then
  PIDFILE=/tmp/vsynth-moto-${2:-55433}.pid
  if [ -f "$PIDFILE" ]; then
    kill "$(cat "$PIDFILE")" 2>/dev/null || true
    rm -f "$PIDFILE"
  fi
  exit 0
fi
PORT=${1:-55433}
BUCKET=${2:-vsynth-test}
if ! python3 -c "import moto.server, flask" >/dev/null 2>&1; then
  python3 -m pip install --quiet 'moto[server]>=5,<6' >&2
fi
if ! curl -fs "http://127.0.0.1:$PORT/" >/dev/null 2>&1; then
  nohup python3 -m moto.server -H 127.0.0.1 -p "$PORT" >/tmp/vsynth-moto.log 2>&1 &
  echo $! > "/tmp/vsynth-moto-$PORT.pid"
  for _ in $(seq 1 100); do
    curl -fs "http://127.0.0.1:$PORT/" >/dev/null 2>&1 && break
    sleep 0.1
  done
fi
curl -fs -X PUT "http://127.0.0.1:$PORT/$BUCKET" >/dev/null
cat <<ENV
export AWS_ENDPOINT=http://127.0.0.1:$PORT
export AWS_ALLOW_HTTP=true
export AWS_ACCESS_KEY_ID=test
export AWS_SECRET_ACCESS_KEY=test
export AWS_REGION=us-east-1
export VSYNTH_TEST_STORAGE=s3://$BUCKET
ENV
