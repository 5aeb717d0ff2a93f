"""``bench/gaze_detectors.py`` without the ``bench`` extra: a run that needs a peer's
package stops with the install command, instead of a table of import errors that would
read as peers refusing the data; a run of our filter alone needs none."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))
sys.path.insert(0, str(ROOT / "bench" / "gaze_lib"))

import gaze_detectors  # noqa: E402


@pytest.fixture
def no_peer_packages(monkeypatch):
    real = importlib.util.find_spec
    peers = set(gaze_detectors.PEER_PACKAGES.values())
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda name, *a: None if name in peers else real(name, *a)
    )


def test_missing_packages_are_those_the_chosen_detectors_need(no_peer_packages):
    missing = gaze_detectors.missing_peer_packages
    assert missing((), ()) == ["I2MC", "pymovements", "remodnav"]
    assert missing((), gaze_detectors.SLOW_PEERS) == ["pymovements", "remodnav"]
    assert missing(("ours", "pm-ivt/tuned"), ()) == ["pymovements"]
    assert missing(("ours", "ours/online"), ()) == []


def test_a_run_with_peers_stops_with_the_install_command(no_peer_packages, capsys):
    with pytest.raises(SystemExit) as stop:
        gaze_detectors.main(["--json", "--skip-throughput", "--seeds", "1"])
    assert stop.value.code == 2
    assert "pip install -e '.[bench]'" in capsys.readouterr().err


def test_our_filter_alone_runs_without_the_extra(no_peer_packages, capsys):
    argv = ["--json", "--skip-throughput", "--seeds", "1", "--detectors", "ours"]
    assert gaze_detectors.main(argv) == 0
    assert '"ours"' in capsys.readouterr().out


@pytest.mark.parametrize(
    "name",
    [
        "pm-ivt/default",
        "pm-idt/default",
        "pm-ihmm/default",
        "remodnav/default",
        "i2mc/default",
    ],
)
def test_each_peer_runs_through_its_library_and_agrees_with_a_simulated_truth(name):
    # the adapters against the real libraries (the bench extra, which set-up installs):
    # a broken call or a misread result scores near 0 or raises; each of these scored
    # 0.42-0.80 on the simulated lab-500Hz report seeds when the README's table was made
    prefix = "pm-" if name.startswith("pm-") else name.split("/")[0]
    pytest.importorskip(gaze_detectors.PEER_PACKAGES[prefix])
    from gaze_peers import PM_DEFAULTS, peers
    from sklearn.metrics import cohen_kappa_score

    from app.gaze.synthetic import LAB_500HZ, generate_recording

    tr = gaze_detectors.trace_of(generate_recording(LAB_500HZ, duration_s=30.0, seed=100))
    mask = peers(PM_DEFAULTS)[name](tr)
    assert mask.shape == tr.t_s.shape and mask.dtype == bool
    kappa = cohen_kappa_score(tr.human[tr.scored] == "fixation", mask[tr.scored])
    assert kappa > 0.3, f"{name}: kappa {kappa:.3f}"
