"""Robot-arm adapters (:class:`app.devices.base.RobotArm`): Kinova arms through the
Kortex API (installed by hand: Kinova ships it outside the package index)."""
