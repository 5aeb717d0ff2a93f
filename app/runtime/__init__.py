"""The runtime: the loops (haptic 1 kHz, gaze, robot ~20 Hz, publish >= 100 Hz and on
each new gaze sample), watchdogs and safe state, e-stop, command queue and recorder.

Public API (imported lazily, so ``import app.runtime`` stays cheap):

- :class:`~app.runtime.core.Core` -- one object, ``tick(now_s)``; drive it yourself
  (headless trials, simulated clock) or through a handle below;
- :func:`~app.runtime.process.start_runtime` -> ``RuntimeProcessHandle`` (the core in its
  own real-time process; :func:`app.system.runtime.start_runtime` builds it from the one
  system config);
- :class:`~app.runtime.local.InProcessRuntime` -- the same handle on a thread (tests, dev);
- :class:`~app.runtime.recorder.ThreadRecorder`, :func:`~app.runtime.recorder.read_trial`;
- :class:`~app.runtime.config.RuntimeConfig`; :class:`~app.runtime.params.ParamSchema`.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "Core": "app.runtime.core",
    "device_clock": "app.runtime.sim_link",
    "InProcessRuntime": "app.runtime.local",
    "RuntimeProcessHandle": "app.runtime.process",
    "start_runtime": "app.runtime.process",
    "ThreadRecorder": "app.runtime.recorder",
    "read_trial": "app.runtime.recorder",
    "RuntimeConfig": "app.runtime.config",
    "ParamSchema": "app.runtime.params",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'app.runtime' has no attribute {name!r}")
