# Devices (the `devices` section of the system config; app/devices/registry.py): one
# mapping per device kind, `type:` choosing the adapter, the rest its settings. Any mix
# of real and simulated devices is allowed; the MuJoCo world runs whenever one is `sim`.
# `gazeguide demo` needs all four `sim` (SIMULATION). Override on the command line with
# --set devices.gaze.type=fake --set devices.gaze.fixate_px=[400,300].
#
# Types: sim (SIMULATION: the MuJoCo scene's eye, hand, camera, arm); fake (no physics,
# scriptable; for runtime development and tests); browser (gaze, haptic: a person at the
# operator page, mouse = gaze, keyboard/drag/gamepad = stylus, no force); real adapters
# where installed (docs/devices.md).
gaze:
  type: sim
haptic:
  type: sim
depth:
  type: sim
robot:
  type: sim
