"""The composition root: the one place that imports runtime, simulation and server
together. Commands parse their arguments, load the one :class:`SystemConfig`
(``--config FILE_OR_DIR``, ``--set section.key=value``) and call a builder here:

- :func:`app.system.build.build_devices` / :func:`app.system.build.build_core`: the
  device set (through the device registry) and the runtime core;
- :func:`app.system.runtime.start_runtime` / :func:`app.system.runtime.build_console`:
  the real-time core process and the console (``gazeguide demo``, ``serve``);
- :func:`app.system.trial.run_trial`: one headless simulated trial (``gazeguide trial``).

Importing this package imports only the config (the builders load MuJoCo, the server...).
"""

from app.system.config import SystemConfig, load_system_config

__all__ = ["SystemConfig", "load_system_config"]
