"""The e-stop station (issue #12: an e-stop that no load on the console delays): its
line to the core (app.runtime.station_line), what it answers (app.server.estop_station),
its process against a real core process, bounded work for slow or oversized requests,
its end with its parent, and its page (app.server.estop_page) in Chromium. Conditions
with generous timeouts; no timing asserted."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import textwrap
import threading
from pathlib import Path

import httpx
import pytest
from waiting import wait_for

from app.runtime.api import EStop, Rearm
from app.runtime.config import RuntimeConfig
from app.runtime.fakes import fake_core_factory, fake_device_factory
from app.runtime.process import start_runtime
from app.runtime.station_line import STATION_WHO, StationLine, StationLineReader
from app.server.estop_page import StationPage, frame_html, page_url
from app.server.estop_station import EStopStation, StationLogic

REPO = Path(__file__).resolve().parents[1]
TOKEN = "station-test-token-0123"
AUTH = {"Authorization": f"Bearer {TOKEN}"}


# ---- the line ----------------------------------------------------------------------


class HoldingCore:
    """The two calls the reader makes on a core, and whether it holds."""

    def __init__(self) -> None:
        self.calls: list = []
        self.holding = False

    def estop_now(self, who: str) -> None:
        self.calls.append(("estop_now", who))
        self.holding = True

    def submit(self, cmd) -> None:
        self.calls.append(cmd)


def test_a_signal_is_seen_once_and_acknowledged_only_once_the_core_holds():
    line = StationLine()
    reader = StationLineReader(line)
    core = HoldingCore()
    assert not reader.engage(core) and core.calls == []
    n = line.signal("abort")
    assert n == 1 and line.acked() == 0
    assert reader.engage(core)
    assert core.calls == [("estop_now", STATION_WHO), EStop(who=STATION_WHO, trial="abort")]
    assert not reader.engage(core)  # seen: not again
    core.holding = False
    reader.ack_if_holding(core)
    assert line.acked() == 0  # no zero force, no acknowledgement
    core.holding = True
    reader.ack_if_holding(core)
    assert line.acked() == 1


def test_an_abort_not_yet_seen_is_not_weakened_by_a_later_pause():
    line = StationLine()
    reader = StationLineReader(line)
    line.signal("abort")
    line.signal("pause")
    assert reader.poll() == "abort"
    reader.ack()
    line.signal("pause")  # after the abort was seen: a pause is a pause
    assert reader.poll() == "pause"
    with pytest.raises(ValueError):
        line.signal("resume")


def test_a_new_reader_takes_earlier_signals_as_seen_and_acknowledged():
    line = StationLine()
    line.signal("pause")
    line.signal("pause")
    reader = StationLineReader(line)  # a restarted core: it starts e-stopped anyway
    assert reader.poll() is None and line.acked() == 2


def test_a_rearm_stamped_before_a_station_estop_is_dropped():
    line = StationLine()
    reader = StationLineReader(line)
    stamp = line.requested()  # the handle queues a Rearm stamped 0 ...
    line.signal("pause")  # ... then the station's e-stop comes first at the core
    assert reader.poll() == "pause"
    assert not reader.admits_rearm(stamp) and reader.dropped_rearms == 1
    assert reader.admits_rearm(line.requested())  # one sent after it applies
    assert StationLineReader(None).poll() is None


# ---- what the station answers -------------------------------------------------------


def _head(method="POST", path="/estop", headers=()) -> bytes:
    lines = [f"{method} {path} HTTP/1.1", "Host: x", *headers]
    return "\r\n".join(lines).encode()


@pytest.mark.parametrize(
    ("head", "status"),
    [
        (b"garbage", 400),
        (b"\xff\xfe / HTTP/1.1", 400),
        (_head(path="/api/estop"), 404),
        (_head(method="GET"), 405),
        (_head(), 401),  # no token
        (_head(headers=["Authorization: Bearer wrong"]), 401),
        (_head(headers=["Authorization: Basic abc"]), 401),
        (_head(headers=["Authorization: Bearer \xe9t\xe9"]), 401),  # UTF-8 bytes
        (b"POST /estop HTTP/1.1\r\nAuthorization: Bearer \xe9\xff", 401),  # latin-1 bytes
        (_head(path="/estop?trial=resume", headers=[f"Authorization: Bearer {TOKEN}"]), 422),
        (_head(path="/estop?trial=abort&trial=pause", headers=[f"Authorization: Bearer {TOKEN}"]),
         422),
        (_head(method="POST", path="/health"), 405),
    ],
)  # fmt: skip
def test_refusals_name_why_and_raise_nothing(head, status):
    line = StationLine()
    logic = StationLogic(line, TOKEN)
    answer, trial = logic.parse(head, "1.2.3.4")
    assert trial is None and answer.status == status and answer.body["detail"]
    assert line.requested() == 0


def test_the_right_token_is_never_locked_out_and_guesses_are():
    line = StationLine()
    logic = StationLogic(line, TOKEN)
    wrong = _head(headers=["Authorization: Bearer guess"])
    codes = [logic.parse(wrong, "1.2.3.4")[0].status for _ in range(12)]
    assert codes[:10] == [401] * 10 and codes[10:] == [429, 429]
    assert logic.parse(wrong, "5.6.7.8")[0].status == 401  # another address: its own count
    answer, trial = logic.parse(_head(headers=[f"Authorization: bearer {TOKEN}"]), "1.2.3.4")
    assert answer is None and trial == "pause"
    answer, trial = logic.parse(
        _head(path="/estop?trial=abort", headers=[f"Authorization: Bearer {TOKEN}"]), "1.2.3.4"
    )
    assert answer is None and trial == "abort"
    health, _ = logic.parse(_head(method="GET", path="/health"), "1.2.3.4")
    assert health.status == 200 and health.body["core_acked"] == 0


# ---- the process --------------------------------------------------------------------


@pytest.fixture()
def core_runtime():
    h = start_runtime(
        device_factory=fake_device_factory,
        core_factory=fake_core_factory,
        runtime_config=RuntimeConfig(realtime={"priority_enabled": False}),
    )
    yield h
    h.close()


def _station(line, **kw) -> EStopStation:
    station = EStopStation(line, host="127.0.0.1", port=0, token=TOKEN, **kw).start()
    station.wait_listening()
    return station


def test_a_station_estop_zeroes_the_core_process_and_a_later_rearm_applies(core_runtime):
    h = core_runtime
    station = _station(h.station_line())
    try:
        wait_for(lambda: h.ticks() > 100)
        assert not h.snapshot().estop
        url = f"http://127.0.0.1:{station.port}"
        r = httpx.post(url + "/estop", headers=AUTH, timeout=10.0)
        assert r.status_code == 200, r.text
        body = r.json()
        assert body["estop"] is True and body["force_zero"] is True and body["core_ack_ms"] >= 0
        snap = wait_for(lambda: (s := h.snapshot()).estop and s)  # shown in the snapshot
        assert all(v == 0.0 for v in snap.force_device_n)
        assert station.info()["alive"] and station.info()["url"].endswith("/estop")
        # a re-arm sent after the station's e-stop is stamped with it: it applies
        h.submit(Rearm(who="t"))
        wait_for(lambda: not h.snapshot().estop)
        assert httpx.get(url + "/health", timeout=10.0).json()["core_acked"] == 1
        # a restarted core comes back e-stopped and answers the same station
        h.restart()
        h.submit(Rearm(who="t"))
        wait_for(lambda: not h.snapshot().estop)
        r = httpx.post(url + "/estop?trial=abort", headers=AUTH, timeout=10.0)
        assert r.status_code == 200 and r.json()["force_zero"] is True
        wait_for(lambda: h.snapshot().estop)
    finally:
        station.close()
    assert not station.alive


class AckingCore(threading.Thread):
    """The core's side of the line on a thread: acknowledges every signal (the station's
    tests need an answer, not a controller)."""

    def __init__(self, line) -> None:
        super().__init__(daemon=True)
        self.reader = StationLineReader(line)
        self.stop = threading.Event()

    def run(self) -> None:
        while not self.stop.wait(0.001):
            if self.reader.poll() is not None:
                self.reader.ack()


@pytest.fixture()
def acking_station():
    """A station (normal priority) whose line an :class:`AckingCore` answers."""
    line = StationLine()
    core = AckingCore(line)
    core.start()
    station = _station(line, fifo_priority=None)
    yield line, station
    station.close()
    core.stop.set()


def test_a_station_that_dies_comes_back_on_its_port(acking_station):
    _, station = acking_station
    port, first = station.port, station.pid
    os.kill(first, signal.SIGKILL)
    wait_for(lambda: station.restarts == 1 and station.alive and station.port == port)
    assert station.pid != first and station.info()["restarts"] == 1
    r = wait_for(lambda: _post_estop(port))  # listening again: the e-stop lands
    assert r.status_code == 200 and r.json()["force_zero"] is True
    station.close()
    assert not station.alive


def _post_estop(port: int):
    try:
        return httpx.post(f"http://127.0.0.1:{port}/estop", headers=AUTH, timeout=10.0)
    except httpx.ConnectError:
        return None  # not listening yet


def test_without_a_core_the_estop_is_signalled_and_said_unconfirmed():
    line = StationLine()
    station = _station(line, fifo_priority=None)
    try:
        r = httpx.post(f"http://127.0.0.1:{station.port}/estop", headers=AUTH, timeout=10.0)
        assert r.status_code == 503 and r.json()["force_zero"] is False
        assert line.requested() == 1  # a core that starts reads it as seen: e-stopped
    finally:
        station.close()


def test_slow_and_oversized_requests_do_not_hold_the_estop(acking_station):
    line, station = acking_station
    slow = socket.create_connection(("127.0.0.1", station.port), timeout=10.0)
    slow.sendall(b"POST /estop HTTP/1.1\r\nHost: x\r\n")  # and never the rest
    big = socket.create_connection(("127.0.0.1", station.port), timeout=10.0)
    big.sendall(b"POST /estop HTTP/1.1\r\nX-Pad: " + b"a" * 9000 + b"\r\n\r\n")
    assert big.recv(200).startswith(b"HTTP/1.1 431")
    # while the slow one is still open, an e-stop is answered
    r = _post_estop(station.port)
    assert r.status_code == 200 and r.json()["force_zero"] is True
    # the slow one is closed once its time is up (empty read: closed, no answer)
    assert slow.recv(200) == b""
    slow.close()
    big.close()
    assert line.acked() == 1


def test_the_station_ends_when_its_parent_is_killed(tmp_path):
    script = textwrap.dedent(
        f"""
        import sys, time
        sys.path.insert(0, {str(REPO)!r})
        from app.runtime.station_line import StationLine
        from app.server.estop_station import EStopStation
        if __name__ == "__main__":
            s = EStopStation(StationLine(), host="127.0.0.1", port=0, token="t" * 20,
                             fifo_priority=None).start()
            s.wait_listening()
            print(s.pid, flush=True)
            time.sleep(120)
        """
    )
    path = tmp_path / "parent.py"
    path.write_text(script)
    parent = subprocess.Popen([sys.executable, str(path)], stdout=subprocess.PIPE, text=True)
    try:
        station_pid = int(parent.stdout.readline())
        os.kill(station_pid, 0)  # it runs
        os.kill(parent.pid, signal.SIGKILL)
        parent.wait(timeout=10.0)

        def gone() -> bool:
            try:
                os.kill(station_pid, 0)
            except ProcessLookupError:
                return True
            # a zombie of the dead parent is reaped by init; its state says it ended
            with open(f"/proc/{station_pid}/stat") as f:
                return f.read().split(") ")[1][0] in "ZX"

        wait_for(gone, timeout_s=20.0)
    finally:
        if parent.poll() is None:
            parent.kill()


# ---- the page (app.server.estop_page) -----------------------------------------------


def test_the_page_is_served_to_get_only_with_a_policy_that_allows_only_itself():
    logic = StationLogic(StationLine(), TOKEN, StationPage.load())
    answer, trial = logic.parse(_head(method="GET", path="/"), "1.2.3.4")
    assert trial is None and answer.status == 200
    raw = answer.to_bytes()
    head, _, html = raw.partition(b"\r\n\r\n")
    assert b"Content-Type: text/html" in head and b"X-Content-Type-Options: nosniff" in head
    csp = next(h for h in head.split(b"\r\n") if h.startswith(b"Content-Security-Policy: "))
    assert b"default-src 'none'" in csp and b"connect-src 'self'" in csp
    assert b"'unsafe-inline'" not in csp and b"sha256-" in csp
    assert b"/estop?trial=" in html and TOKEN.encode() not in html  # no token in the page
    assert logic.parse(_head(method="POST", path="/"), "1.2.3.4")[0].status == 405
    assert (
        StationLogic(StationLine(), TOKEN).parse(_head(method="GET", path="/"), "x")[0].status
        == 404
    )  # a station without its page: the e-stop alone


@pytest.mark.parametrize(
    ("bound", "host_header", "reached"),
    [
        ("127.0.0.1", "evil.example:8080", "127.0.0.1"),  # a fixed bind: its own host
        ("0.0.0.0", "lab-pc.local:8080", "lab-pc.local"),  # a wildcard: the browser's
        ("0.0.0.0", "[fe80::1]:8080", "[fe80::1]"),
        ("0.0.0.0", None, "127.0.0.1"),
        ("0.0.0.0", 'x"><script>', "127.0.0.1"),  # not a plain host: never in the page
        ("::", "a b:80", "127.0.0.1"),
    ],
)
def test_the_page_address_is_where_the_browser_reaches_it(bound, host_header, reached):
    url = page_url(bound, 8001, "a/b+c d", host_header=host_header)
    assert url == f"http://{reached}:8001/#token=a%2Fb%2Bc%20d"
    assert url in frame_html(url)
    with pytest.raises(ValueError):
        frame_html('http://x/" onload="alert(1)')


@pytest.mark.browser
def test_the_page_in_chromium_stops_the_core_and_names_a_refusal(acking_station, browser):
    line, station = acking_station
    page = browser.new_page(viewport={"width": 320, "height": 140})
    page.set_default_timeout(120_000)  # a loaded 2-core machine; a bound, not a timing
    try:
        page.goto(page_url("127.0.0.1", station.port, TOKEN))
        assert "token" not in page.url  # taken out of the address bar at once
        page.get_by_role("button", name="E-STOP").click()
        page.wait_for_selector('#answer[data-state="stopped"]')
        assert "force zero" in page.locator("#answer").text_content()
        assert line.acked() == 1
        # opened on its own, it asks for the token once; a wrong one is named, not sent on
        page.goto(f"http://127.0.0.1:{station.port}/")
        page.get_by_label("supervisor token").fill("wrong-token")
        page.get_by_role("button", name="E-STOP").click()
        page.wait_for_selector('#answer[data-state="refused"]')
        assert page.locator("#answer").text_content().startswith("401")
        assert line.requested() == 1
        page.get_by_label("supervisor token").fill(TOKEN)
        page.get_by_role("button", name="E-STOP").click()
        page.wait_for_selector('#answer[data-state="stopped"]')
        assert line.acked() == 2
    finally:
        page.close()
