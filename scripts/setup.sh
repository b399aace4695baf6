#!/usr/bin/env bash
# Idempotent set-up on a fresh machine: a virtualenv in .venv with aicd installed
# (editable) and its dev tools; rt-tests (cyclictest) from apt where we are root.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
stamp=.venv/.aicd-installed
if [ ! -f "$stamp" ] || [ pyproject.toml -nt "$stamp" ]; then
  .venv/bin/python -m pip install -q --upgrade pip >/dev/null
  .venv/bin/python -m pip install -q -e '.[dev]'
  touch "$stamp"
fi
if ! command -v cyclictest >/dev/null 2>&1 && [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
  (apt-get install -y -qq rt-tests >/dev/null 2>&1 \
    || { apt-get update -qq >/dev/null 2>&1 && apt-get install -y -qq rt-tests >/dev/null 2>&1; }) \
    || echo "setup: rt-tests (cyclictest) could not be installed; 'aicbench loop' will report null" >&2
fi
# Headless Chromium for the web view's browser tests (tests/web/test_web_browser.py skips,
# saying why, where this cannot be installed). Debian's packages only: selenium is given
# /usr/bin/chromedriver and never downloads a browser or a driver.
if { [ ! -x /usr/bin/chromium ] || [ ! -x /usr/bin/chromedriver ]; } \
  && [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
  (apt-get install -y -qq chromium chromium-driver >/dev/null 2>&1 \
    || { apt-get update -qq >/dev/null 2>&1 \
         && apt-get install -y -qq chromium chromium-driver >/dev/null 2>&1; }) \
    || echo "setup: chromium/chromium-driver could not be installed; the browser tests will skip" >&2
fi
