#!/usr/bin/env bash
# Set up, then run the main job on the simulated default.
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/setup.sh
exec .venv/bin/aicd demo --config config/sim.yaml "$@"
