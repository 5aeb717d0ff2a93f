"""MuJoCo simulation of the study tasks (everything here is SIMULATION).

- :mod:`app.sim.layout`: ``object_layout(task, seed=)``, the fixed geometry and the
  camera's placement (no MuJoCo);
- :mod:`app.sim.scene`: ``build_model(task, seed=)``, ``reset_data``; names of joints,
  sites, camera.
- :mod:`app.sim.world`: ``SimWorld``, the world the simulated devices of
  :mod:`app.devices` (``type: sim`` per kind) run on; the system builds it
  (:func:`app.system.build.build_devices`);
- :mod:`app.sim.trial`: ``TrialResult`` of a headless trial
  (:func:`app.system.trial.run_trial` runs one);
- :mod:`app.sim.frames`: the camera image rendered from a joint state (console side).
- :mod:`app.sim.intent_fit`: the intent model fitted from simulated collection sessions.
- :mod:`app.sim.camera`, :mod:`app.sim.eye`, :mod:`app.sim.operator`,
  :mod:`app.sim.monitor`, :mod:`app.sim.arm`: the pieces.

Importing this package imports nothing heavy (MuJoCo loads with the submodules).
"""
