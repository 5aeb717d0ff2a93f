"""Faults in plain words (console and operator page): no Python exception's form."""

from __future__ import annotations

import pytest

from app.server.telemetry import plain_fault


@pytest.mark.parametrize(
    ("message", "want"),
    [
        ("e-stop latched (re-arm to continue)", "E-stop pressed"),
        ("gaze: ValueError: timestamps must not decrease: 2.04 after 2.05", "Gaze tracking"),
        ("haptic: DeviceDisconnected: USB cable pulled", "is disconnected (USB cable pulled)"),
        ("robot: hold failed: RuntimeError('x')", "The robot stopped with an error"),
        ("stylus data older than 50 ms: zero force, robot holds", "No fresh data from the stylus"),
    ],
)
def test_known_faults_read_as_plain_words(message, want):
    text = plain_fault(message)
    assert want in text
    assert "ValueError" not in text and "DeviceDisconnected" not in text
    if not message.startswith(("e-stop", "stylus")):
        assert text.endswith("fix the cause, then re-arm.")


def test_an_unknown_message_is_shown_as_it_is():
    assert plain_fault("something new") == "something new"
