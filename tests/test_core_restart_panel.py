"""The console panel's "Restart core" button: shown only while the core is dead,
supervisor only, brings the core back e-stopped; a command sent while the core is
dead says so instead of raising. In-process runtime over fakes, a stand-in GUI."""

from __future__ import annotations

import dataclasses
import time
from types import SimpleNamespace

from gui_stub import StubGui
from waiting import wait_for

from app.devices.fake_set import make_fake_devices
from app.runtime.core import Core
from app.runtime.fakes import FakeAssist, FakeGazePipeline
from app.runtime.local import InProcessRuntime
from app.server.console_gui import ClientPanel, History

RESTART = "Restart core (comes back e-stopped)"


class DyingClock:
    def __init__(self) -> None:
        self.die = False
        self.t = 0.0

    def __call__(self) -> float:
        if self.die:
            raise RuntimeError("clock gone")
        self.t += 0.001
        return self.t


def test_restart_button_shows_for_a_dead_core_and_restarts_it():
    clock = DyingClock()
    core = Core(make_fake_devices(clock), assist=FakeAssist(), gaze_pipeline=FakeGazePipeline())
    rt = InProcessRuntime(core, clock=clock, realtime=False)
    try:
        client = SimpleNamespace(client_id=3, gui=StubGui())
        panel = ClientPanel(client, runtime=rt, token="sekret", history=History())
        h = client.gui.by_label
        panel.refresh(rt.snapshot())
        assert not h[RESTART].visible and h[RESTART].disabled  # alive; observer
        clock.die = True
        wait_for(lambda: rt.snapshot().extra["core"]["alive"] is False)
        panel.refresh(rt.snapshot())
        assert h[RESTART].visible
        h[RESTART].user_sets(True, client)  # an observer's (spoofed) click does nothing
        time.sleep(0.2)
        assert rt.snapshot().extra["core"]["restarts"] == 0
        h["token"].value = "sekret"
        h["Become supervisor"].user_sets(True, client)
        assert panel.supervisor and not h[RESTART].disabled
        h["E-STOP"].user_sets(True, client)  # the core is dead: said, not raised
        assert "not sent" in panel.login_msg.content
        clock.die = False
        h[RESTART].user_sets(True, client)
        wait_for(lambda: rt.snapshot().extra["core"]["restarts"] == 1)
        s = rt.snapshot()
        assert s.extra["core"]["alive"] and s.estop  # back, e-stopped
        wait_for(lambda: "core restarted" in panel.login_msg.content)
        panel.refresh(rt.snapshot())
        assert not h[RESTART].visible
    finally:
        rt.close()


def test_the_demo_loop_survives_a_core_that_died_since_its_snapshot():
    from app.runtime.api import CoreUnavailable
    from app.system.demo_loop import TrialLoop

    class DiesOnSubmit:
        def __init__(self, snap):
            self.snap, self.tries = snap, 0

        def snapshot(self):
            return self.snap

        def submit(self, cmd):
            self.tries += 1
            raise CoreUnavailable("core process died: killed by SIGKILL")

    clock = DyingClock()
    core = Core(make_fake_devices(clock), assist=FakeAssist(), gaze_pipeline=FakeGazePipeline())
    rt = DiesOnSubmit(core.snapshot())  # idle, no e-stop: the loop starts a trial
    TrialLoop(rt).poll()
    assert rt.tries == 1


def test_the_demo_loop_seeds_wrap_inside_the_seed_range():
    from app.runtime.api import SEED_LIMIT, StartTrial
    from app.system.demo_loop import TrialLoop

    class Records:
        def __init__(self, snap):
            self.snap, self.sent = snap, []

        def snapshot(self):
            return self.snap

        def submit(self, cmd):
            self.sent.append(cmd)

    clock = DyingClock()
    core = Core(make_fake_devices(clock), assist=FakeAssist(), gaze_pipeline=FakeGazePipeline())
    # a trial of the last valid seed ended: the next trial's seed wraps to 0
    rt = Records(dataclasses.replace(core.snapshot(), trial_state="succeeded"))
    loop = TrialLoop(rt, pause_s=0.0, first_seed=SEED_LIMIT - 2)
    loop.poll()  # the end is seen
    loop.poll()  # the pause is over: seed SEED_LIMIT - 1
    loop.poll()
    loop.poll()  # and the next one
    seeds = [c.seed for c in rt.sent if isinstance(c, StartTrial)]
    assert seeds == [SEED_LIMIT - 1, 0]
