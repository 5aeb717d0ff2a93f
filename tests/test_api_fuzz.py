"""A schema fuzz of the whole console API (issue #12): schemathesis generates requests
from the served OpenAPI document -- valid ones and ones that break it (wrong types,
out-of-range numbers, missing fields, odd strings) -- and sends each, with the
supervisor's token, to the app in front of the REAL runtime in simulation (conftest's
``sim_runtime``, as ``gazeguide demo`` starts it).

Every answer must be below 500, and a refused request (4xx) must change nothing: no
command reached the runtime and the parameters are as they were. Bounded: a fixed
number of examples per operation (:data:`EXAMPLES_PER_OPERATION`), about half a minute
on a 2-core machine, deterministic (schemathesis' derandomised generation).
"""

from __future__ import annotations

import collections
import sys
import time

import pytest
import schemathesis
from hypothesis import HealthCheck, settings

from app.server.guard import GuessLimiter
from app.server.http_api import create_app
from app.server.routers.intent import CollectionSettings

TOKEN = "fuzz-token"
AUTH = {"Authorization": f"Bearer {TOKEN}"}
EXAMPLES_PER_OPERATION = 15


class Recorder:
    """The runtime (``inner``, set once the module's runtime runs), remembering every
    command that reached it."""

    def __init__(self) -> None:
        self.inner = None
        self.sent: list = []

    def submit(self, command) -> None:
        self.sent.append(command)
        self.inner.submit(command)

    def __getattr__(self, name):
        return getattr(self.inner, name)


RECORDER = Recorder()
STATUS_COUNTS: collections.Counter = collections.Counter()  # printed at the end (-s)
CALL_S = [0.0]  # time spent answering, of the whole run
# built at import: schemathesis reads the served OpenAPI document to make the tests
APP = create_app(
    token=TOKEN,
    operator_token="fuzz-operator",
    runtime=RECORDER,
    camera=lambda: RECORDER.camera_frame(),
    # the fuzzer sends the right token every time; the lockout has its own tests
    guess_limiter=GuessLimiter(max_failures=10**9),
    # and writes faster than a person: the write limit has its own tests too (a 429
    # would stop a fuzzed request before the checks this fuzzes)
    writes_per_s=1e6,
    write_burst=10**6,
    token_writes_per_s=1e6,
    token_write_burst=10**6,
)
schema = schemathesis.openapi.from_asgi("/openapi.json", APP)
schema.config.generation.update(
    modes=["positive", "negative"],
    max_examples=EXAMPLES_PER_OPERATION,
    deterministic=True,
    database="none",
)


@pytest.fixture(scope="module")
def recorder(sim_runtime, tmp_path_factory):
    """:data:`APP` running (its lifespan holds the runtime) over a recording wrapper of
    the module's real runtime; intent recordings go to a temporary folder."""
    from fastapi.testclient import TestClient

    RECORDER.inner = sim_runtime
    APP.state.intent_collection = CollectionSettings(directory=tmp_path_factory.mktemp("intent"))
    with TestClient(APP):  # the lifespan: app.state.api for every fuzzed request
        yield RECORDER
    RECORDER.inner = None
    total = sum(STATUS_COUNTS.values())
    print(f"\nAPI fuzz: {total} requests, by status: {dict(sorted(STATUS_COUNTS.items()))}, "
          f"{CALL_S[0]:.1f} s answering", file=sys.stderr)  # fmt: skip


@schema.parametrize()
@settings(
    max_examples=EXAMPLES_PER_OPERATION,
    deadline=None,
    suppress_health_check=list(HealthCheck),
)
def test_no_request_gives_a_server_error_or_changes_anything_when_refused(
    case, recorder, live_runtime
):
    params_before = recorder.params()
    sent_before = len(recorder.sent)
    t0 = time.perf_counter()
    # a core restart spawns a process: over 10 s (the default) at a load of 10 here
    response = case.call(headers={**(case.headers or {}), **AUTH}, timeout=120)
    CALL_S[0] += time.perf_counter() - t0
    STATUS_COUNTS[response.status_code] += 1
    assert response.status_code < 500, (
        f"{case.method} {case.formatted_path}: {response.status_code} {response.text[:300]}"
    )
    if 400 <= response.status_code < 500:
        assert len(recorder.sent) == sent_before, (
            f"refused ({response.status_code}) but queued {recorder.sent[sent_before:]}"
        )
        time.sleep(0.002)  # a tick: a stray command would show by now
        assert recorder.params() == params_before
