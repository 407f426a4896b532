#!/usr/bin/env bash
# Create .venv (if missing) and install the package with its test extras into it.
# Idempotent: a second run only reinstalls the package itself.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
  .venv/bin/python -m pip install -q --upgrade pip
fi
# Non-editable: installs lib/mpc_landing/<node> and share/ for `ros2 run` and the ament index.
# Extras: test tools, plus the optional cluster (Dask distributed) and parquet (pyarrow)
# extras, so the LocalCluster and Parquet tests run rather than skip.
.venv/bin/python -m pip install -q --disable-pip-version-check '.[test,cluster,parquet]' 2>&1 \
  | grep -v "is ignored: it is neither a file nor a directory" || true
rm -rf build ./*.egg-info
.venv/bin/python -c "import mpc_landing, rclpy, proxsuite, daqp" \
  || { echo "setup failed: the package or a dependency does not import" >&2; exit 1; }
