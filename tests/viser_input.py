"""Typing into the console's viser fields from Playwright (the browser tests)."""

from __future__ import annotations

#: a page timer set after a fill: it fires after viser's 50 ms send throttle
AFTER_THROTTLE_JS = "() => new Promise((done) => setTimeout(done, 100))"


def enter_in_viser_field(box, text: str) -> None:
    """Fill a viser text field and press Enter once the value has gone to the server.
    viser's client sends a field's value, its form's dirty mark and the form's submit
    through one throttled sender (50 ms) with a single pending slot, so an Enter right
    after the fill can replace the value's update: the server then sees an empty field.
    The wait is a page timer set after the fill: timers fire in deadline order, so when it
    fires the sender's 50 ms timer has fired too, however late a starved page runs them."""
    box.fill(text)
    box.evaluate(AFTER_THROTTLE_JS)
    box.press("Enter")
