"""The controller core stays pure: importing it pulls in no I/O layers, no simulator, and
no scikit-learn (that is imported only inside IntentModel.fit)."""

from __future__ import annotations

import json
import subprocess
import sys


def test_controller_imports_no_io_layers_nor_sklearn():
    code = (
        "import json, sys; import app.controller; print(json.dumps(sorted(m for m in sys.modules)))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=60
    )
    mods = set(json.loads(out.stdout))
    for banned in ("sklearn", "mujoco", "app.devices", "app.runtime", "app.server", "app.sim",
                   "app.config", "fastapi", "viser"):  # fmt: skip
        assert not any(m == banned or m.startswith(banned + ".") for m in mods), banned
