"""The e-stop station's page (``web/estop.html``, what a supervisor's console panel
shows in a frame) in headless Debian Chromium, for ``bench/estop.py``: a click on its
E-STOP goes from the browser to the station, past the console's process."""

from __future__ import annotations

import chromium  # bench/browser_lib/chromium.py, on sys.path as the bench puts it

# clicks the page's button as a user's click does (its submit handler posts to the
# station) and resolves with the answer's state once the page shows the station's answer:
# no Playwright actionability waits or selector polling in the timed part. The handler
# sets the state to "sending" before it posts, so the last sample's answer, still shown,
# is never taken for this one.
CLICK_AND_WAIT = """(timeoutMs) => new Promise((resolve) => {
  const answer = document.getElementById("answer");
  const shown = () => ["stopped", "refused", "unreachable"].includes(answer.dataset.state);
  const seen = new MutationObserver(() => {
    if (shown()) { seen.disconnect(); resolve(answer.dataset.state); }
  });
  seen.observe(answer, { attributes: true, attributeFilter: ["data-state"] });
  setTimeout(() => { seen.disconnect(); resolve("no answer"); }, timeoutMs);
  document.getElementById("stop").click();
})"""


class StationPageProbe:
    """One page on the station; :meth:`click` per sample. ``unconfirmed``: clicks whose
    answer was not ``force zero``."""

    def __init__(self, url: str, *, timeout_s: float) -> None:
        from playwright.sync_api import sync_playwright

        self._timeout_ms = timeout_s * 1e3
        self._pw = sync_playwright().start()
        try:
            self._browser = chromium.launch(self._pw, webgl=False)
            self.page = self._browser.new_page(viewport={"width": 360, "height": 140})
            self.page.goto(url, wait_until="load", timeout=90_000)
            self.page.wait_for_selector("#stop", timeout=90_000)
        except Exception:
            self._pw.stop()
            raise
        self.unconfirmed = 0

    def click(self) -> None:
        if self.page.evaluate(CLICK_AND_WAIT, self._timeout_ms) != "stopped":
            self.unconfirmed += 1

    def close(self) -> None:
        try:
            self._browser.close()
        finally:
            self._pw.stop()
