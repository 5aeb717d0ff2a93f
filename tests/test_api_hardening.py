"""Issue #12, the request side: no request can kill the core or get a 500, nothing is
read before the token is checked, wrong tokens are rate-limited, the e-stop never
waits for the thread pool, WebSockets check their Origin, and a token that cannot travel
in a header is refused at start. Against the real runtime in simulation (conftest)."""

from __future__ import annotations

import json
import socket
import threading
import time
from contextlib import contextmanager, suppress

import pytest
import uvicorn
from fastapi.testclient import TestClient
from starlette.websockets import WebSocketDisconnect

from app.cli import main
from app.runtime.api import (
    CoreUnavailable,
    EStop,
    MarkOutcome,
    OperatorInput,
    Rearm,
    SetIntentModel,
    SetOperator,
    SetParams,
    StartTrial,
)
from app.server.errors import json_safe
from app.server.guard import GuessLimiter, origin_allowed, token_problem
from app.server.http_api import MAX_BODY_BYTES, create_app, server_config

TOKEN = "test-token"
OP_TOKEN = "operator-token"
AUTH = {"Authorization": f"Bearer {TOKEN}"}
JSON = {**AUTH, "Content-Type": "application/json"}


@pytest.fixture()
def client(recorded_runtime):
    app = create_app(token=TOKEN, operator_token=OP_TOKEN, runtime=recorded_runtime)
    with TestClient(app) as c:
        c.rt = recorded_runtime
        yield c


# ---- the commands' own checks -------------------------------------------------------

BAD_COMMANDS = [
    (lambda: StartTrial(seed=-1), "StartTrial.seed"),
    (lambda: StartTrial(seed=2**31), "StartTrial.seed"),
    (lambda: StartTrial(seed=10**400), "StartTrial.seed"),
    (lambda: StartTrial(seed=1.5), "StartTrial.seed"),
    (lambda: StartTrial(seed=True), "StartTrial.seed"),
    (lambda: StartTrial(study_trial_id=-3), "StartTrial.study_trial_id"),
    (lambda: StartTrial(who="x" * 201), "StartTrial.who"),
    (lambda: MarkOutcome(success=True, reason="r" * 201), "MarkOutcome.reason"),
    (lambda: MarkOutcome(success="yes"), "MarkOutcome.success"),
    (lambda: MarkOutcome(success=True, reason="\udc80"), "MarkOutcome.reason"),
    (lambda: EStop(trial="explode"), "EStop.trial"),
    (lambda: Rearm(trial="later"), "Rearm.trial"),
    (lambda: OperatorInput(gaze_x_px=float("nan")), "OperatorInput.gaze_x_px"),
    (lambda: OperatorInput(gaze_y_px=float("inf")), "OperatorInput.gaze_y_px"),
    (lambda: OperatorInput(gaze_x_px=1e6), "OperatorInput.gaze_x_px"),
    (lambda: OperatorInput(stylus_delta_device_m=(0, 0, 1.0)), "stylus_delta_device_m"),
    (lambda: OperatorInput(stylus_delta_device_m=(0, 0)), "stylus_delta_device_m"),
    (lambda: OperatorInput(close="no"), "OperatorInput.close"),
    (lambda: SetOperator(kind="robot"), "SetOperator.kind"),
    (lambda: SetIntentModel(model_json="x" * 1_000_001), "SetIntentModel.model_json"),
    (lambda: SetIntentModel(model_json="{}", name="n" * 201), "SetIntentModel.name"),
    (lambda: SetParams(update={"sigma": 0.4}), "SetParams.update"),
]


@pytest.mark.parametrize(("make", "field"), BAD_COMMANDS, ids=[f for _, f in BAD_COMMANDS])
def test_a_command_refuses_a_bad_field_naming_it(make, field):
    with pytest.raises(ValueError, match=field.replace(".", r"\.")):
        make()


def test_good_commands_are_made():
    assert StartTrial(seed=2**31 - 1).seed == 2**31 - 1
    assert OperatorInput(gaze_x_px=-10000, stylus_delta_device_m=(0.05, -0.05, 0)).close is None
    assert MarkOutcome(success=False, reason="é" * 200).reason


def test_json_safe_makes_every_value_encodable():
    values = [float("nan"), float("inf"), 10**400, "\udc80x", b"\xff\x00", {"k": [1e308]}]
    text = json.dumps(json_safe(values), allow_nan=False, ensure_ascii=False)
    text.encode("utf-8")  # no lone surrogate left
    assert "inf" in text and "an integer of 401 digits" in text


# ---- no 500 for any bad value -------------------------------------------------------

BAD_SEEDS = ["-1", "2147483648", "1" + "0" * 400, "1e400", "NaN", "Infinity", "-Infinity", "1.5"]


@pytest.mark.parametrize("seed", BAD_SEEDS)
def test_bad_seed_is_a_422_naming_seed_and_queues_nothing(client, seed):
    r = client.post("/api/trial/start", content=f'{{"seed": {seed}}}', headers=JSON)
    assert r.status_code == 422, r.text
    assert r.json()["detail"][0]["field"] == "seed"
    assert client.rt.sent == []


@pytest.mark.parametrize(
    "body",
    [
        '{"sigma": NaN}',
        '{"sigma": Infinity}',
        '{"sigma": 1e400}',
        '{"d": [1, 2, -Infinity]}',
        '{"boundary_stiffness_n_per_m": ' + "9" * 5000 + "}",  # past Python's int limit
        '{"task": "\\udc80"}',
        "{not json",
        '"a string"',
        "[1, 2]",
    ],
)
def test_bad_params_are_4xx_never_500_and_change_nothing(client, body):
    before = client.get("/api/params").json()
    r = client.put("/api/params", content=body, headers=JSON)
    assert 400 <= r.status_code < 500, r.text
    r.json()  # a JSON answer (it used to fail to encode and give 500)
    assert client.rt.sent == []
    assert client.get("/api/params").json() == before


def test_lone_surrogate_in_a_text_is_a_422_naming_it(client):
    r = client.post(
        "/api/trial/outcome", content='{"success": true, "reason": "\\udc80"}', headers=JSON
    )
    assert r.status_code == 422 and r.json()["detail"][0]["field"] == "reason", r.text
    assert client.rt.sent == []


@pytest.mark.parametrize("ctype", ["text/plain", "application/x-www-form-urlencoded", "image/png"])
def test_a_body_that_is_not_json_is_415(client, ctype):
    r = client.put(
        "/api/params", content=b'{"sigma": 0.4}', headers={**AUTH, "Content-Type": ctype}
    )
    assert r.status_code == 415, r.text
    r = client.put("/api/params", content=b"\xff\xfe\x00garbage", headers=AUTH)  # none at all
    assert r.status_code == 415
    assert client.rt.sent == []


def test_non_utf8_json_is_4xx(client):
    r = client.put("/api/params", content=b'{"task": "\xff"}', headers=JSON)
    assert 400 <= r.status_code < 500
    assert client.rt.sent == []


def test_non_ascii_authorization_is_401_not_500(client):
    for raw in (b"Bearer \xff\xfe", "Bearer tökén".encode(), b"\xe2\x98\x83"):
        r = client.post("/api/estop", headers={"Authorization": raw})
        assert r.status_code == 401, r.text
    assert client.rt.sent == []


def test_operator_token_passes_the_guard_but_not_a_supervisor_route(client):
    r = client.post("/api/estop", headers={"Authorization": f"Bearer {OP_TOKEN}"})
    assert r.status_code == 403
    r = client.post(
        "/api/operator_input",
        json={"gaze_x_px": 1.0},
        headers={"Authorization": f"Bearer {OP_TOKEN}"},
    )
    assert r.status_code == 200, r.text


def test_core_unavailable_is_503_with_the_reason(recorded_runtime):
    class DeadCore:
        def __init__(self, inner):
            self.inner = inner

        def submit(self, command):
            raise CoreUnavailable("core process died: OverflowError")

        def __getattr__(self, name):
            return getattr(self.inner, name)

    with TestClient(create_app(token=TOKEN, runtime=DeadCore(recorded_runtime))) as c:
        for path in ("/api/estop", "/api/trial/start", "/api/rearm"):
            r = c.post(path, headers=AUTH)
            assert r.status_code == 503 and r.json() == {
                "detail": "core process died: OverflowError"
            }
        r = c.put("/api/params", json={"sigma": 0.4}, headers=AUTH)
        assert r.status_code == 503


# ---- token guesses ------------------------------------------------------------------


def test_wrong_tokens_get_429_at_once_but_missing_tokens_never(recorded_runtime):
    limiter = GuessLimiter(max_failures=5, window_s=60.0)
    app = create_app(token=TOKEN, runtime=recorded_runtime, guess_limiter=limiter)
    with TestClient(app) as c:
        for _ in range(20):  # no token at all: not a guess
            assert c.post("/api/trial/start").status_code == 401
        for i in range(5):
            r = c.post("/api/trial/start", headers={"Authorization": f"Bearer guess{i}"})
            assert r.status_code == 401
        r = c.post("/api/trial/start", headers={"Authorization": "Bearer guess-again"})
        assert r.status_code == 429 and int(r.headers["retry-after"]) >= 1
        assert r.headers["connection"] == "close"  # answered at once, the body never read
        assert c.post("/api/trial/start").status_code == 401  # still not counted
        assert c.post("/api/estop", headers={"Authorization": "Bearer x"}).status_code == 429
        # the right token is never locked out (the supervisor shares the guesser's
        # address: all of loopback is one), on any route: the e-stop and every other
        assert c.post("/api/estop", headers=AUTH).status_code == 200
        assert c.post("/api/trial/start", headers=AUTH).status_code == 200
        r = c.post("/api/trial/start", headers={"Authorization": "Bearer guess-5"})
        assert r.status_code == 429  # and the lockout goes on for the guesser
        assert [type(cmd) for cmd in recorded_runtime.sent] == [EStop, StartTrial]


def test_the_operator_token_is_never_locked_out_either(recorded_runtime):
    limiter = GuessLimiter(max_failures=2, window_s=60.0)
    app = create_app(
        token=TOKEN, operator_token=OP_TOKEN, runtime=recorded_runtime, guess_limiter=limiter
    )
    with TestClient(app) as c:
        for i in range(3):
            c.post("/api/operator", headers={"Authorization": f"Bearer g{i}"}, json={})
        body = {"kind": "simulated"}
        wrong = c.post("/api/operator", headers={"Authorization": "Bearer g"}, json=body)
        assert wrong.status_code == 429
        right = c.post("/api/operator", headers={"Authorization": f"Bearer {OP_TOKEN}"}, json=body)
        assert right.status_code == 200, right.text


def test_guess_limiter_forgets_after_its_window():
    lim = GuessLimiter(max_failures=2, window_s=10.0)
    lim.failed("a", 0.0)
    lim.failed("a", 1.0)
    assert lim.retry_after_s("a", 2.0) == pytest.approx(8.0)
    assert lim.retry_after_s("b", 2.0) == 0.0
    assert lim.retry_after_s("a", 11.5) == 0.0


# ---- bodies are limited and not read before the token -------------------------------


@contextmanager
def served(app):
    """The app on a real loopback socket (uvicorn), for what TestClient cannot show:
    when the server answers relative to what was sent."""
    server = uvicorn.Server(server_config(app, host="127.0.0.1", port=0))  # the console's
    t = threading.Thread(target=server.run, daemon=True)
    t.start()
    t_end = time.monotonic() + 20
    while not server.started:
        assert time.monotonic() < t_end and t.is_alive(), "server did not start"
        time.sleep(0.02)
    try:
        yield server.servers[0].sockets[0].getsockname()[1]
    finally:
        server.should_exit = True
        t.join(timeout=5)


def _raw_request(port: int, head: str, body_chunks=(), *, timeout_s: float = 5.0) -> bytes:
    """Send ``head`` then ``body_chunks`` (stopping when the server answers or closes);
    the first bytes of the answer."""
    with socket.create_connection(("127.0.0.1", port), timeout=timeout_s) as s:
        s.sendall(head.encode("latin-1"))
        s.setblocking(False)
        answer = b""
        for chunk in body_chunks:
            with suppress(BlockingIOError):
                answer += s.recv(4096)
            if answer:
                break
            try:
                s.sendall(chunk)
            except (BlockingIOError, BrokenPipeError, ConnectionResetError):
                break
        s.settimeout(timeout_s)
        while b"\r\n\r\n" not in answer:
            try:
                data = s.recv(4096)
            except (TimeoutError, ConnectionResetError):
                break
            if not data:
                break
            answer += data
        return answer


def test_a_huge_unauthenticated_upload_is_refused_before_its_body(recorded_runtime):
    app = create_app(token=TOKEN, runtime=recorded_runtime)
    with served(app) as port:
        for length, refusals in ((300 * 1024 * 1024, (b"401", b"413")), (60_000, (b"401",))):
            t0 = time.monotonic()
            head = (
                "PUT /api/params HTTP/1.1\r\nHost: 127.0.0.1\r\n"
                f"Content-Type: application/json\r\nContent-Length: {length}\r\n\r\n"
            )
            answer = _raw_request(port, head)  # no body byte sent: a reader would wait
            assert answer[9:12] in refusals, answer[:200]
            assert time.monotonic() - t0 < 2.0
    assert recorded_runtime.sent == []


def test_an_authenticated_oversized_body_is_413_from_its_length(recorded_runtime):
    app = create_app(token=TOKEN, runtime=recorded_runtime)
    with served(app) as port:
        head = (
            f"PUT /api/params HTTP/1.1\r\nHost: 127.0.0.1\r\nAuthorization: Bearer {TOKEN}\r\n"
            f"Content-Type: application/json\r\nContent-Length: {MAX_BODY_BYTES + 1}\r\n\r\n"
        )
        answer = _raw_request(port, head)
        assert answer.startswith(b"HTTP/1.1 413"), answer[:200]
    assert recorded_runtime.sent == []


def test_a_chunked_body_is_cut_off_at_the_limit(recorded_runtime):
    app = create_app(token=TOKEN, runtime=recorded_runtime)
    chunk = b"x" * 16384
    sent = []

    def chunks():
        for _ in range(10_000):  # 160 MB if nothing stopped it
            sent.append(len(chunk))
            yield b"%x\r\n%s\r\n" % (len(chunk), chunk)

    with served(app) as port:
        head = (
            f"PUT /api/params HTTP/1.1\r\nHost: 127.0.0.1\r\nAuthorization: Bearer {TOKEN}\r\n"
            "Content-Type: application/json\r\nTransfer-Encoding: chunked\r\n\r\n"
        )
        answer = _raw_request(port, head, chunks())
        assert answer.startswith(b"HTTP/1.1 413"), answer[:200]
    # stopped near the limit (plus what the kernel's socket buffers took), not at 160 MB
    assert sum(sent) < 32 * 1024 * 1024
    assert recorded_runtime.sent == []


def test_the_estop_does_not_wait_for_the_thread_pool(recorded_runtime):
    """Every worker of the shared thread pool is busy (48 reads of the parameters held
    inside the handler, a plain one); the e-stop is still answered and queued."""
    release = threading.Event()

    class SlowParams:
        def __init__(self, inner):
            self.inner = inner

        def params(self):
            release.wait(60)
            return self.inner.params()

        def __getattr__(self, name):
            return getattr(self.inner, name)

    import httpx

    app = create_app(token=TOKEN, runtime=SlowParams(recorded_runtime))
    with served(app) as port:
        url = f"http://127.0.0.1:{port}"
        threads = [
            threading.Thread(
                target=lambda: httpx.get(f"{url}/api/params", timeout=70),
                daemon=True,
            )
            for _ in range(48)
        ]
        for t in threads:
            t.start()
        time.sleep(1.0)  # the pool's 40 workers are all held now
        try:
            # queued behind the pool it would wait the full minute; 15 s leaves room for
            # a loaded 2-core machine
            r = httpx.post(f"{url}/api/estop", headers=AUTH, timeout=15)
            assert r.status_code == 200
            assert isinstance(recorded_runtime.sent[-1], EStop)
            assert httpx.get(f"{url}/api/status", timeout=15).status_code == 200
        finally:
            release.set()
            for t in threads:
                t.join(timeout=70)


# ---- WebSockets ---------------------------------------------------------------------


def test_stream_refuses_a_foreign_origin(client):
    with (
        pytest.raises(WebSocketDisconnect) as info,
        client.websocket_connect("/api/stream", headers={"Origin": "http://evil.example"}) as ws,
    ):
        ws.receive_text()
    assert info.value.code == 1008
    with client.websocket_connect("/api/stream", headers={"Origin": "http://127.0.0.1:8000"}) as ws:
        assert json.loads(ws.receive_text())["type"] == "telemetry"


def test_origin_rule():
    assert origin_allowed(None, "127.0.0.1", None)
    assert origin_allowed("http://localhost:8080", "127.0.0.1", None)
    assert not origin_allowed("http://evil.example", "127.0.0.1", "127.0.0.1:8000")
    assert origin_allowed("http://lab-pc:8080", "lab-pc", None)
    assert not origin_allowed("http://evil.example", "lab-pc", "lab-pc:8000")
    assert origin_allowed("http://10.0.0.5:8080", "0.0.0.0", "10.0.0.5:8000")
    assert not origin_allowed("http://evil.example", "0.0.0.0", "10.0.0.5:8000")
    assert not origin_allowed("null", "127.0.0.1", None)


def test_stream_drops_a_message_flood(recorded_runtime):
    from websockets.sync.client import connect

    n = 3000
    app = create_app(token=TOKEN, runtime=recorded_runtime)
    with served(app) as port, connect(f"ws://127.0.0.1:{port}/api/stream") as ws:
        for i in range(n):
            ws.send(json.dumps({"type": "ping", "t": i}))
        pongs, error = 0, None
        t_end = time.monotonic() + 20
        while error is None and time.monotonic() < t_end:
            msg = json.loads(ws.recv(timeout=10))
            if msg["type"] == "pong":
                pongs += 1
            elif msg["type"] == "error":
                error = msg["detail"]
    assert error is not None and "too many messages" in error
    assert pongs < n


def test_stream_answers_bad_operator_input_without_dying(client):
    with client.websocket_connect(f"/api/stream?token={OP_TOKEN}") as ws:
        ws.send_text('{"type": "operator_input", "gaze_x_px": NaN}')
        ws.send_text('{"type": "ping", "t": 1e400}')
        kinds = []
        while len(kinds) < 2:
            msg = json.loads(ws.receive_text())
            if msg["type"] != "telemetry":
                kinds.append(msg["type"])
        assert kinds == ["error", "pong"]
    assert client.rt.sent == []


# ---- tokens at start ----------------------------------------------------------------


@pytest.mark.parametrize("token", ["pässwort", "two words", "tab\there", "\x7f"])
def test_a_token_that_cannot_travel_in_a_header_is_refused_at_start(token, capsys):
    assert token_problem(token) is not None
    for flag in ("--token", "--operator-token"):
        code = main(["demo", flag, token])
        err = capsys.readouterr().err
        assert code == 2 and f"{flag} refused" in err and "Traceback" not in err, err


def test_a_plain_token_is_fine():
    assert token_problem("abc-DEF_123.~") is None
