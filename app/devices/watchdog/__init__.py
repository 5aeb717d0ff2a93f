"""The device-side force watchdog: a real haptic device and a real arm driven from a
small process of their own (as dVRK keeps its IO loop apart from the controller).

The core writes force and motion commands into shared memory (:mod:`.link`); the
device process (:mod:`.process`) hosts the haptic device's servo callback, which
outputs the commanded force only while the core's last force command is younger than
``force_timeout_s`` (5 ms) and zero otherwise, and a loop that forwards robot commands
and stops the arm when the last one is older than ``robot_timeout_s``. It exits
cleanly (zero force, arm stopped, devices closed) when the core process dies, which it
sees as the end of its pipe to the core. The core sees the devices through
:mod:`.proxies`, ordinary :class:`~app.devices.base.HapticDevice` /
:class:`~app.devices.base.RobotArm` objects, so the runtime does not change.
"""
