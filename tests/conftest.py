"""Fixtures shared by the test modules.

``sim_runtime``: the real runtime in simulation, started the way ``gazeguide demo``
starts it (:func:`app.system.runtime.start_runtime` on the system config's embedded
defaults: every device simulated, the core in its own process, SCHED_FIFO when granted).
One key differs from the demo: no recording (nothing to keep). Real-time priority stays
on: the core's clock is the simulation's, and at normal priority on a loaded 2-core
machine the simulation fell to a quarter of real time, so every wall-clock wait in a
test would have had to guess the load. One runtime per test module: starting one costs
a few seconds, and a module's tests put it back as they found it (``live_runtime``).
"""

from __future__ import annotations

import os

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

from app.runtime.api import (  # noqa: E402
    ParamsUpdate,
    Rearm,
    ResetTrial,
    SetOperator,
    SetParams,
)
from app.system.build import initial_params  # noqa: E402
from app.system.config import SystemConfig, load_system_config  # noqa: E402

TEST_OVERRIDES = ("runtime.recording.enabled=false",)


@pytest.fixture(scope="session")
def sim_system_config() -> SystemConfig:
    """The demo's system config (embedded defaults) with :data:`TEST_OVERRIDES`."""
    return load_system_config(None, TEST_OVERRIDES)


@pytest.fixture(scope="module")
def sim_runtime(sim_system_config):
    """The real-time runtime over the simulation, as ``gazeguide demo`` starts it."""
    from app.system.runtime import start_runtime

    handle = start_runtime(sim_system_config)
    yield handle
    handle.close()


@pytest.fixture()
def live_runtime(sim_runtime, sim_system_config):
    """The module's runtime for one test; afterwards re-armed, the simulated operator
    back, the initial parameters restored and the trial reset, each through the command
    queue like any client."""
    yield sim_runtime
    if not sim_runtime.core_alive:
        return
    initial = initial_params(sim_system_config)
    for cmd in (
        Rearm(who="test-teardown"),
        SetOperator(kind="simulated", who="test-teardown"),
        SetParams(ParamsUpdate(**initial.model_dump()), who="test-teardown"),
        ResetTrial(who="test-teardown"),
    ):
        sim_runtime.submit(cmd)


class RecordingRuntime:
    """A runtime handle that remembers every command sent through it (``sent``) and
    passes everything on to the real one."""

    def __init__(self, inner) -> None:
        self.inner = inner
        self.sent: list = []

    def submit(self, command) -> None:
        self.sent.append(command)
        self.inner.submit(command)

    def __getattr__(self, name):
        return getattr(self.inner, name)


@pytest.fixture()
def recorded_runtime(live_runtime) -> RecordingRuntime:
    """``live_runtime`` behind a :class:`RecordingRuntime`."""
    return RecordingRuntime(live_runtime)
