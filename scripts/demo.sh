#!/usr/bin/env bash
# Set up (idempotent), then run the simulated demo console. Extra args go to
# `gazeguide demo` (e.g. --token T --port 8080 --api-port 8000).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export MUJOCO_GL=egl PYOPENGL_PLATFORM=egl
exec .venv/bin/gazeguide demo "$@"
