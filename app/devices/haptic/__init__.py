"""Haptic-device adapters (:class:`app.devices.base.HapticDevice`): the Geomagic / 3D
Systems Touch through pyOpenHaptics, a 3D mouse through pyspacemouse."""
