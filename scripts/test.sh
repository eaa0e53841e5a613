#!/usr/bin/env bash
# Run the whole test suite on a fresh machine: set up .venv, make sure Debian's
# Chromium is there for the browser tests, then pytest. Extra arguments go to pytest.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
if [ ! -x /usr/bin/chromium ]; then
  if command -v apt-get >/dev/null 2>&1; then
    SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
    $SUDO apt-get update -qq >/dev/null 2>&1 || true
    echo "scripts/test.sh: installing Debian's chromium for the browser tests" >&2
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq chromium >/dev/null \
      || { echo "scripts/test.sh: apt-get install chromium failed; the browser tests need /usr/bin/chromium" >&2; exit 1; }
  fi
fi
exec .venv/bin/python -m pytest "$@"
