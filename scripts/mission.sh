#!/usr/bin/env bash
# Set up (first run) and run the main job, writing its figure and metrics to out/.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup_env.sh
mkdir -p out
exec .venv/bin/mpc-landing mpc-demo --plot out/mpc_demo.png --json out/mpc_demo.json "$@"
