"""``gazeguide devices list`` and ``devices check``: the LSL check for real over
loopback (an outlet in the test), failures that say what is missing, and a mixed
real/simulated system built from one config."""

from __future__ import annotations

import math
import threading
import time

import pytest

pylsl = pytest.importorskip("pylsl")
pylsl.set_config_content("[multicast]\nResolveScope = machine\n[ports]\nIPv6 = disable\n")

from app.cli import main  # noqa: E402


class _Outlet:
    """A ``Gaze`` stream (x, y; no validity channel) pushed at ``rate_hz`` on a thread."""

    def __init__(self, name: str, rate_hz: float = 100.0) -> None:
        info = pylsl.StreamInfo(name, "Gaze", 2, rate_hz, pylsl.cf_float32, f"{name}-id")
        self.outlet = pylsl.StreamOutlet(info)
        self.rate_hz = rate_hz
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        i = 0
        while not self._stop.wait(1.0 / self.rate_hz) and i < 100_000:
            x = math.nan if i % 10 == 0 else 100.0 + i % 50  # every tenth sample lost
            self.outlet.push_sample([x, 200.0])
            i += 1

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join(5.0)


def test_list_shows_adapters_and_sdks_exit_0(capsys):
    assert main(["devices", "list", "--timeout", "0.2"]) == 0
    out = capsys.readouterr().out
    assert "gaze    lsl" in out and "pylsl: installed" in out
    assert "tobii_research: not installed" in out
    assert "robot   kortex" in out and "kortex_api: not installed" in out
    assert "haptic  sim" in out and "built in" in out


def test_check_lsl_streams_and_reports_rate_first(capsys):
    with _Outlet("gg-check-gaze"):
        rc = main(["devices", "check", "--gaze", "lsl:gg-check-gaze", "--seconds", "1.5",
                   "--set", "devices.gaze.resolve_timeout_s=10"])  # fmt: skip
    out = capsys.readouterr().out
    assert rc == 0, out
    lines = out.splitlines()
    assert lines[0].startswith("gaze lsl (gg-check-gaze)")
    assert lines[1].strip().startswith("rate: ")
    rate = float(lines[1].split()[1])
    assert 20.0 < rate < 200.0  # pushed at 100 Hz: loose bounds, a loaded machine
    assert "dropouts:" in lines[2] and "invalid/lost" in lines[2]
    assert int(lines[2].split()[1]) >= 1  # the NaN samples counted as lost
    assert "latency:" in out and "x_px: 1" in out
    assert "haptic" not in out and "robot" not in out  # only what was named


def test_check_failures_say_what_is_missing(capsys):
    rc = main(["devices", "check", "--gaze", "lsl:gg-nobody", "--seconds", "0.5",
               "--set", "devices.gaze.resolve_timeout_s=0.3"])  # fmt: skip
    assert rc == 1
    assert "NOT CONNECTED" in capsys.readouterr().out
    assert main(["devices", "check", "--robot", "kortex", "--seconds", "0.5"]) == 1
    out = capsys.readouterr().out
    assert "MISSING" in out and "not on the package index" in out
    assert main(["devices", "check", "--haptic", "touch", "--seconds", "0.5"]) == 1
    assert "gazeguide[touch]" in capsys.readouterr().out
    assert main(["devices", "check", "--seconds", "1"]) == 2  # nothing named
    assert main(["devices", "check", "--gaze", "nosuch"]) == 2
    assert "unknown gaze device type" in capsys.readouterr().err


def test_mixed_system_real_lsl_gaze_with_simulated_rest():
    from app.system.build import build_devices
    from app.system.config import load_system_config

    with _Outlet("gg-mixed"):
        cfg = load_system_config(
            None,
            ["devices.gaze.type=lsl", "devices.gaze.stream_name=gg-mixed",
             "devices.gaze.resolve_timeout_s=10"],
        )  # fmt: skip
        ds = build_devices(cfg)
        try:
            from app.devices.gaze.lsl import LslGaze

            assert isinstance(ds.gaze, LslGaze) and ds.gaze.is_connected
            assert type(ds.haptic).__name__ == "SimHaptic"
            batch = ds.gaze.read_fresh(10.0)
            assert batch
            # stamped on the runtime's clock (the simulated world's here), not the host's
            world_t = ds.sim.world.t_s
            assert all(abs(s.t_s - world_t) < 1.0 for s in batch)
        finally:
            for d in ds.all():
                d.close()


def test_serve_path_runs_the_core_on_a_real_lsl_tracker_with_the_simulated_rest(
    tmp_path, monkeypatch
):
    """What ``gazeguide serve --config`` starts (the core process), on a mix: a real LSL
    gaze stream, simulated stylus, camera and arm (SIMULATION)."""
    from app.system.config import load_system_config
    from app.system.runtime import start_runtime

    lsl_cfg = tmp_path / "lsl_api.cfg"  # the core process reads it: loopback only
    lsl_cfg.write_text("[multicast]\nResolveScope = machine\n[ports]\nIPv6 = disable\n")
    monkeypatch.setenv("LSLAPICFG", str(lsl_cfg))
    cfg_dir = tmp_path / "cfg"
    cfg_dir.mkdir()
    (cfg_dir / "devices.yaml").write_text(
        "gaze: {type: lsl, stream_name: gg-serve, screen_width_px: 1920, "
        "screen_height_px: 1080, resolve_timeout_s: 20}\n"
    )
    cfg = load_system_config(cfg_dir, ["runtime.recording.enabled=false"])
    with _Outlet("gg-serve"):
        runtime = start_runtime(cfg, start_timeout_s=120.0)
        try:
            deadline = time.monotonic() + 60.0
            snap = runtime.snapshot()
            while time.monotonic() < deadline and snap.extra.get("gaze_samples", 0) < 20:
                time.sleep(0.05)
                snap = runtime.snapshot()
            assert snap.extra.get("gaze_samples", 0) >= 20  # the real stream reached the core
            assert snap.simulated  # the rest is the simulation's
        finally:
            runtime.close()
