"""Issue #12, a flood with a right token: each token's writes are rate-limited at the
request guard (429 at once, the body unread) except the e-stop and the re-arm; the
console asks for more CPU weight and says in the status what it got
(app.server.priority). Rates far below what the test does (a token a quarter of an
hour), so nothing here depends on timing."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import textwrap

import pytest
from fastapi.testclient import TestClient

from app.runtime.api import EStop, Rearm, SetParams
from app.server import priority
from app.server.guard import SAFETY_PATHS
from app.server.http_api import create_app
from tests.test_api_hardening import served

TOKEN = "test-token"
OP_TOKEN = "operator-token"
AUTH = {"Authorization": f"Bearer {TOKEN}"}
OP_AUTH = {"Authorization": f"Bearer {OP_TOKEN}"}
SLOW = 1e-3  # tokens a second: none comes back during a test


def _app(runtime, burst: int, token_burst: int = 1000):
    return create_app(
        token=TOKEN,
        operator_token=OP_TOKEN,
        runtime=runtime,
        writes_per_s=SLOW,
        write_burst=burst,
        token_writes_per_s=SLOW,
        token_write_burst=token_burst,
    )


def test_writes_over_the_limit_get_429_but_estop_and_rearm_never(recorded_runtime):
    with TestClient(_app(recorded_runtime, burst=3)) as c:
        for _ in range(3):
            assert c.put("/api/params", json={"sigma": 0.4}, headers=AUTH).status_code == 200
        r = c.put("/api/params", json={"sigma": 0.5}, headers=AUTH)
        assert r.status_code == 429, r.text
        assert int(r.headers["retry-after"]) >= 1
        assert "supervisor" in r.json()["detail"]
        assert c.post("/api/trial/start", headers=AUTH).status_code == 429  # every write
        assert c.get("/api/params").status_code == 200  # reads are not limited
        for _ in range(10):  # a runaway script cannot keep the supervisor from these
            assert c.post("/api/estop", headers=AUTH).status_code == 200
            assert c.post("/api/rearm", headers=AUTH).status_code == 200
        # the operator's token has a bucket of its own
        r = c.post("/api/operator", json={"kind": "simulated"}, headers=OP_AUTH)
        assert r.status_code == 200
    kinds = [type(cmd) for cmd in recorded_runtime.sent]
    assert kinds.count(SetParams) == 3  # the refused ones queued nothing
    assert kinds.count(EStop) == 10 and kinds.count(Rearm) == 10
    assert {"/api/estop", "/api/rearm"} == SAFETY_PATHS


def test_one_connection_over_its_rate_leaves_the_others_theirs(recorded_runtime):
    import httpx

    with served(_app(recorded_runtime, burst=3, token_burst=5)) as port:
        url = f"http://127.0.0.1:{port}"
        with (
            httpx.Client(base_url=url, headers=AUTH) as looping,
            httpx.Client(base_url=url, headers=AUTH) as other,
        ):
            codes = [looping.put("/api/params", json={"sigma": 0.4}).status_code for _ in range(4)]
            assert codes == [200, 200, 200, 429]
            r = looping.put("/api/params", json={"sigma": 0.4})
            # its small body was read: the connection stays (no fresh bucket by reconnecting)
            assert r.status_code == 429 and r.headers.get("connection") != "close"
            # another connection with the same token has its own share...
            assert [
                other.put("/api/params", json={"sigma": 0.4}).status_code for _ in range(2)
            ] == [
                200,
                200,
            ]
            # ...up to the token's cap over all its connections (5 here; its own has 1)
            assert other.put("/api/params", json={"sigma": 0.4}).status_code == 429
            assert other.post("/api/estop").status_code == 200  # never limited

        def head_only(path: str) -> bytes:
            # a bigger body announced but never sent: refused at once, not waited for
            with socket.create_connection(("127.0.0.1", port), timeout=30) as s:
                s.sendall(
                    f"PUT {path} HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer {TOKEN}\r\n"
                    "Content-Type: application/json\r\nContent-Length: 60000\r\n\r\n".encode()
                )
                return s.recv(4096)

        answer = head_only("/api/params")
        assert answer.startswith(b"HTTP/1.1 429") and b"connection: close" in answer.lower()
    assert sum(isinstance(c, SetParams) for c in recorded_runtime.sent) == 5


def test_status_says_what_priority_the_console_got(recorded_runtime):
    got = priority.PriorityResult(-10, 0, False, "nice -10 refused (no permission)")
    app = create_app(token=TOKEN, runtime=recorded_runtime, console_priority=got.to_json())
    with TestClient(app) as c:
        s = c.get("/api/status").json()
    assert s["console_priority"] == {
        "requested_nice": -10,
        "nice": 0,
        "granted": False,
        "message": "nice -10 refused (no permission)",
    }


def test_a_refused_priority_is_reported_not_raised(monkeypatch):
    current = os.getpriority(os.PRIO_PROCESS, 0)

    def refuse(which, who, value):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(priority.os, "setpriority", refuse)
    got = priority.raise_priority(max(-20, current - 1))
    assert not got.granted and got.nice == current
    assert "refused" in got.message and "CAP_SYS_NICE" in got.message
    priority.restore_priority(got)  # nothing to restore: no error either
    kept = priority.raise_priority(min(19, current + 1))  # never made lower-priority
    assert kept.nice == current
    with pytest.raises(ValueError):
        priority.raise_priority(-21)


def test_every_thread_gets_the_nice_value_and_gets_it_back():
    """In a child process (the test's own must keep its priority): where permitted, every
    thread, also one started before, runs at the value; restore puts them back."""
    code = textwrap.dedent(
        """
        import os, threading, json
        from app.server import priority
        stop = threading.Event()
        t = threading.Thread(target=stop.wait); t.start()
        def nices():
            return sorted({os.getpriority(os.PRIO_PROCESS, int(x))
                           for x in os.listdir("/proc/self/task")})
        before = nices()
        got = priority.raise_priority(max(-20, before[0] - 2))
        during = nices()
        priority.restore_priority(got)
        print(json.dumps([got.granted, got.nice, before, during, nices()]))
        stop.set(); t.join()
        """
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True
    )
    granted, nice, before, during, after = __import__("json").loads(out.stdout)
    if granted:
        assert during == [nice] and after == before
    else:  # not permitted here: nothing changed, and it said so
        assert during == before == after


@pytest.mark.parametrize("value", ["-30", "20", "high"])
def test_a_bad_console_nice_is_refused_at_start(value, capsys):
    from app.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["demo", "--console-nice", value])
    err = capsys.readouterr().err
    assert exc.value.code == 2 and "--console-nice" in err and "Traceback" not in err
