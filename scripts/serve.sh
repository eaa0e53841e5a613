#!/usr/bin/env bash
# Start the dashboard at http://127.0.0.1:5006/app (set up .venv first if needed).
# Extra arguments go to `panel serve`, e.g. --port 5007 or --address 0.0.0.0.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
exec .venv/bin/panel serve app --address 127.0.0.1 --port 5006 --allow-websocket-origin 127.0.0.1:5006 --allow-websocket-origin localhost:5006 "$@"
