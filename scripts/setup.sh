#!/usr/bin/env bash
# One-time set-up on a fresh Debian machine: system packages (headless Chromium for the
# browser tests, Mesa for offscreen MuJoCo rendering with MUJOCO_GL=egl), then a virtual
# environment in .venv with the package and its test extras. Safe to run again.
set -euo pipefail
cd "$(dirname "$0")/.."

APT_PACKAGES=(chromium libegl1 libegl-mesa0 libgl1 libgl1-mesa-dri libglx-mesa0 libosmesa6)
missing=()
for pkg in "${APT_PACKAGES[@]}"; do
  dpkg -s "$pkg" >/dev/null 2>&1 || missing+=("$pkg")
done
if [ ${#missing[@]} -gt 0 ]; then
  if [ "$(id -u)" -eq 0 ]; then SUDO=""; else SUDO="sudo"; fi
  echo "setup: installing ${missing[*]}" >&2
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${missing[@]}" >/dev/null
fi

PYTHON=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  "$PYTHON" -m venv .venv
fi
.venv/bin/python -m pip install -q --upgrade pip >/dev/null 2>&1 || true
# the test set-up includes the optional extras "ray" (the distributed study test) and
# "bench" (the fixation peers of bench/gaze_detectors.py, whose adapters are tested)
.venv/bin/python -m pip install -q -e ".[test,ray,bench]"
