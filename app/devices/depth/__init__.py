"""Depth / colour camera adapters (:class:`app.devices.base.DepthCamera`): Intel
RealSense (live or a recording) and any OpenCV camera (colour only)."""
