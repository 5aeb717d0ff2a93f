"""Calibration of a real set-up, written into the system config (so ``--config`` loads
it): the camera's pose in the robot's world frame from a ChArUco board
(:mod:`.camera`), the eye tracker's screen onto the video pane (:mod:`.screen`), and the
stylus workspace onto the robot's (:mod:`.workspace`). :mod:`.store` writes the results.
"""
