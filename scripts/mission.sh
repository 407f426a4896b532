#!/usr/bin/env bash
# Set up (first run) and fly the main job: the simulated landing mission on the default
# scenario (ROS-free core, the same code the nodes run), writing its figure and result.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup_env.sh
mkdir -p out
# --nominal: the file's fixed values (the README figure); without it the seed draws the
# scenario's randomize: block, as eval does.
exec .venv/bin/mpc-landing mission --nominal --plot out/mission.png --json out/mission.json "$@"
