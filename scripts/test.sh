#!/usr/bin/env bash
# The whole test suite, from a fresh clone or an existing checkout.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup_env.sh
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
# Static checks first (seconds): lint, and the layering contract of setup.cfg
# (cli > nodes > io > evaluation > sim > flight; the core imports no ROS).
.venv/bin/ruff check --quiet --select E4,E7,E9,F,W6,I --line-length 100 mpc_landing test scripts
.venv/bin/lint-imports --no-cache --config setup.cfg > /dev/null || .venv/bin/lint-imports --no-cache --config setup.cfg
exec .venv/bin/python -m pytest -q "$@"
