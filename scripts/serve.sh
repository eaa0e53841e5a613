#!/usr/bin/env bash
# Start the dashboard at http://127.0.0.1:5006/app (set up .venv first if needed).
# Extra arguments go to `panel serve`, e.g. --port 5007 or --address 0.0.0.0.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
# Each session computes in its own worker thread; glibc gives every thread its own malloc arena, which keeps
# freed result arrays resident. Two arenas keep the server's memory flat (tests/browser/test_soak.py measures it).
export MALLOC_ARENA_MAX=${MALLOC_ARENA_MAX:-2}
# The sessions' arrays are small: OpenBLAS's worker threads only compete with the Python threads for the
# two cores (benchmarks/results/speed_after.md: same speed when quiet, up to 3x slower under load).
export OPENBLAS_NUM_THREADS=${OPENBLAS_NUM_THREADS:-1}
# --setup app/main.py applies the server-wide settings before the first request (tornado's limit on query
# arguments, the fork server of the child processes that compute heavy runs: app/layout.configure_server).
exec .venv/bin/panel serve app --setup app/main.py --address 127.0.0.1 --port 5006 --allow-websocket-origin 127.0.0.1:5006 --allow-websocket-origin localhost:5006 "$@"
