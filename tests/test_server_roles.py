"""Roles on the console API, on the real simulated core: the operator token is for
operator input and hand-over only; the supervisor's does everything; reads need none.
And 20 hand-overs in a row latch no fault (issue #13)."""

from __future__ import annotations

import contextlib
import os
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import pytest  # noqa: E402
from fastapi.testclient import TestClient  # noqa: E402
from waiting import wait_for

from app.runtime.local import InProcessRuntime  # noqa: E402
from app.server.http_api import create_app  # noqa: E402
from app.system.build import build_core, build_devices  # noqa: E402
from app.system.config import load_system_config  # noqa: E402

SUP, OP = "supervisor-token", "operator-token"
AS_SUP = {"Authorization": f"Bearer {SUP}"}
AS_OP = {"Authorization": f"Bearer {OP}"}


@contextlib.contextmanager
def sim_api():
    cfg = load_system_config(None)  # everything simulated
    rt = InProcessRuntime(build_core(build_devices(cfg), cfg), realtime=True)
    try:
        with TestClient(create_app(token=SUP, operator_token=OP, runtime=rt)) as c:
            yield c
    finally:
        rt.close()


def status(c) -> dict:
    return c.get("/api/status").json()


def test_tokens_must_differ():
    with pytest.raises(ValueError, match="differ"):
        create_app(token=SUP, operator_token=SUP, runtime=object())


def test_operator_token_operates_but_never_supervises():
    with sim_api() as c:
        assert c.get("/api/status").status_code == 200  # no token needed to read
        supervisor_only = [
            ("post", "/api/estop", None),
            ("post", "/api/rearm", None),
            ("post", "/api/trial/start", None),
            ("post", "/api/trial/stop", None),
            ("put", "/api/params", {"mode": "guidance"}),
        ]
        for method, path, body in supervisor_only:
            r = getattr(c, method)(path, headers=AS_OP, **({"json": body} if body else {}))
            assert r.status_code == 403, (path, r.text)
            assert "supervisor only" in r.json()["detail"]
            r = getattr(c, method)(path, **({"json": body} if body else {}))
            assert r.status_code == 401
        assert status(c)["estop"] is False and status(c)["mode"] != "guidance"
        # the operator's own rights
        assert c.post("/api/operator", json={"kind": "person"}, headers=AS_OP).status_code == 200
        wait_for(lambda: status(c)["operator"] == "person")
        r = c.post("/api/operator_input", json={"gaze_x_px": 300, "gaze_y_px": 200}, headers=AS_OP)
        assert r.status_code == 200
        with c.websocket_connect("/api/stream") as ws:
            ws.send_json({"type": "auth", "token": OP})
            while (m := ws.receive_json())["type"] != "auth":
                pass
            assert m == {"type": "auth", "ok": True, "role": "operator"}
        # the supervisor may do the operator's part too
        r = c.post("/api/operator", json={"kind": "simulated"}, headers=AS_SUP)
        assert r.status_code == 200
        assert c.post("/api/estop", headers=AS_SUP).status_code == 200
        wait_for(lambda: status(c)["estop"])


def test_twenty_handovers_latch_no_fault():
    with sim_api() as c:
        c.post("/api/trial/start", headers=AS_SUP)
        wait_for(lambda: status(c)["trial_state"] == "running")
        for i in range(20):
            kind = "person" if i % 2 == 0 else "simulated"
            assert c.post("/api/operator", json={"kind": kind}, headers=AS_OP).status_code == 200
            wait_for(lambda kind=kind: status(c)["operator"] == kind)
            if kind == "person":  # the person moves the mouse over the image a while
                for k in range(10):
                    body = {"gaze_x_px": 200 + 10 * k, "gaze_y_px": 240}
                    c.post("/api/operator_input", json=body, headers=AS_OP)
                    time.sleep(0.01)
            time.sleep(0.15)  # both sources' samples around the switch reach the core
            s = status(c)
            assert s["faults"] == [] and not s["holding"], (i, s["faults"])
            assert s["trial_state"] in ("running", "succeeded", "failed"), s
        s = status(c)
        assert s["faults"] == [] and s["trial_state"] != "aborted"


def test_estop_pauses_or_aborts_the_trial_over_the_api():
    with sim_api() as c:
        c.post("/api/trial/start", headers=AS_SUP)
        wait_for(lambda: status(c)["trial_state"] == "running")
        assert c.post("/api/estop", json={"trial": "later"}, headers=AS_SUP).status_code == 422
        assert c.post("/api/estop", headers=AS_SUP).json() == {"queued": "estop", "trial": "pause"}
        s = wait_for(lambda: (lambda s: s if s["trial_state"] == "paused" else None)(status(c)))
        assert s["estop"] and s["faults_plain"][0].startswith("E-stop pressed")
        t_paused = s["trial_elapsed_s"]
        time.sleep(0.3)
        assert status(c)["trial_elapsed_s"] == pytest.approx(t_paused)
        c.post("/api/rearm", headers=AS_SUP)
        wait_for(lambda: status(c)["trial_state"] == "running")
        assert c.post("/api/estop", json={"trial": "abort"}, headers=AS_SUP).status_code == 200
        s = wait_for(lambda: (lambda s: s if s["trial_state"] == "aborted" else None)(status(c)))
        assert s["failure_reason"].startswith("e-stop by")
