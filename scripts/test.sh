#!/usr/bin/env bash
# Set up (idempotent), then lint, check the import contracts (pyproject.toml
# [tool.importlinter], docs/architecture.md) and run the whole test suite. Extra args go
# to pytest.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export MUJOCO_GL=egl PYOPENGL_PLATFORM=egl
.venv/bin/ruff check .
.venv/bin/ruff format --check .
.venv/bin/lint-imports --no-cache
set +e
.venv/bin/python -m pytest -q "$@"
rc=$?
set -e
if [ "$rc" -eq 5 ]; then
  echo "pytest collected no tests: that is a failure" >&2
  exit 1
fi
exit "$rc"
