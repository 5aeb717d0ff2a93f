"""Every subcommand, given what a user can get wrong (bad paths, negative and huge
numbers, missing files, a busy port), answers with a one-line error and exit code 2,
never a traceback; nothing is started (issue #13)."""

from __future__ import annotations

import socket

import pytest

from app.cli import main

GOOD_TRIAL = ["trial", "--task", "grasping", "--assist", "none"]

CASES = [
    (["demo", "--seed", "-1"], "out of range"),
    (["demo", "--seed", "99999999999"], "out of range"),
    (["demo", "--seed", "ten"], "not a whole number"),
    (["demo", "--port", "0"], "out of range"),
    (["demo", "--api-port", "70000"], "out of range"),
    (["demo", "--task", "juggling"], "invalid choice"),
    (["demo", "--config", "/nonexistent/configs"], "/nonexistent/configs"),
    (["demo", "--set", "runtime.haptic_rate_hz=-5"], "haptic_rate_hz"),
    (["demo", "--set", "no-equals-sign"], "no-equals-sign"),
    (["demo", "--record", "../elsewhere"], "study"),
    (["serve", "--config", "/nonexistent/system.yaml"], "/nonexistent/system.yaml"),
    (["serve", "--port", "-8080"], "out of range"),
    ([*GOOD_TRIAL, "--seed", "-1"], "out of range"),
    ([*GOOD_TRIAL, "--seed", "1e99"], "not a whole number"),
    ([*GOOD_TRIAL, "--participant", "-3"], "out of range"),
    ([*GOOD_TRIAL, "--config", "/nonexistent"], "/nonexistent"),
    (["trial", "--task", "grasping"], "--assist"),
    (["gaze", "detect", "/nonexistent/in.csv", "-o", "/tmp/out.csv"], "cannot read"),
    (["gaze", "synth", "/nonexistent/x.csv"], "cannot write /nonexistent/x.csv"),
    (["gaze", "synth", "/tmp/x.csv", "--duration-s", "-1"], "--duration-s"),
    (["gaze", "synth", "/tmp/x.csv", "--duration-s", "1e12"], "--duration-s"),
    (["gaze", "synth", "/tmp/x.csv", "--seed", "-1"], "--seed"),
]


@pytest.mark.parametrize(("argv", "says"), CASES, ids=[" ".join(a) for a, _ in CASES])
def test_bad_input_is_an_error_not_a_traceback(argv, says, capsys):
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's own usage errors
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2, err
    assert "Traceback" not in err
    assert says in err, err


def test_gaze_detect_truth_column_must_exist(tmp_path, capsys):
    csv = tmp_path / "in.csv"
    csv.write_text("t_s,x_px,y_px\n0.0,1,1\n0.1,1,1\n")
    code = main(["gaze", "detect", str(csv), "-o", str(tmp_path / "o.csv"), "--truth-column", "x"])
    assert code == 2 and "no column 'x'" in capsys.readouterr().err


def test_gaze_detect_scores_against_synth_truth(tmp_path, capsys):
    rec = tmp_path / "synth.csv"
    assert main(["gaze", "synth", str(rec), "--duration-s", "10"]) == 0
    out = tmp_path / "labels.csv"
    assert main(["gaze", "detect", str(rec), "-o", str(out), "--truth-column", "true_label"]) == 0
    err = capsys.readouterr().err
    line = next(ln for ln in err.splitlines() if ln.startswith("against 'true_label'"))
    pct = float(line.split(":", 1)[1].split("%")[0])
    assert 50.0 < pct <= 100.0  # scored: a number, not a constant
    assert "fixation" in line and "saccade" in line


@pytest.mark.parametrize("which", ["--port", "--api-port", "--estop-port"])
def test_a_busy_port_is_named_busy(which, capsys):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        busy = s.getsockname()[1]
        others = {"--port": "18766", "--api-port": "18765", "--estop-port": "18767"}
        args = [a for f, p in others.items() if f != which for a in (f, p)]
        code = main(["demo", which, str(busy), *args])
    err = capsys.readouterr().err
    assert code == 2 and f"port {busy} on 127.0.0.1 is busy" in err and which in err


def _options_without_help() -> list[str]:
    import argparse

    from app.cli import build_parser

    missing = []

    def walk(parser, path):
        for action in parser._actions:  # argparse's documented-by-use action list
            if isinstance(action, argparse._SubParsersAction):
                for name, sub in action.choices.items():
                    walk(sub, [*path, name])
            elif isinstance(action, argparse._HelpAction):
                continue
            elif not action.help:
                missing.append(" ".join([*path, action.dest]))

    walk(build_parser(), ["gazeguide"])
    return missing


def test_every_option_of_the_session_commands_has_help():
    session = ("gazeguide demo", "gazeguide serve", "gazeguide trial", "gazeguide gaze")
    assert [m for m in _options_without_help() if m.startswith(session)] == []


def test_every_option_of_every_subcommand_has_help():
    assert _options_without_help() == []
