"""MuJoCo simulation of the study tasks (everything here is SIMULATION).

- :mod:`app.sim.layout`: ``object_layout(task, seed=)``, the fixed geometry and the
  camera's placement (no MuJoCo);
- :mod:`app.sim.scene`: ``build_model(task, seed=)``, ``reset_data``; names of joints,
  sites, camera.
- :mod:`app.sim.devices`: ``make_sim_devices(task, seed, config)`` -> ``DeviceSet``
  (``simulated=True``, ``extras["world"]``, ``extras["trial_monitor"]``);
- :mod:`app.sim.world`: ``SimWorld``, the world those devices run on.
- :mod:`app.sim.trial`: ``run_trial(task=, assist=, intent_adjusted=, seed=)`` headless.
- :mod:`app.sim.intent_fit`: the intent model fitted from simulated collection sessions.
- :mod:`app.sim.camera`, :mod:`app.sim.eye`, :mod:`app.sim.operator`,
  :mod:`app.sim.monitor`, :mod:`app.sim.arm`: the pieces.

Importing this package imports nothing heavy (MuJoCo loads with the submodules).
"""
