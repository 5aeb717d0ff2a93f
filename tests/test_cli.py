"""The gazeguide command: help works and an unknown subcommand fails cleanly."""

from __future__ import annotations

import subprocess
import sys

import pytest

from app.cli import build_parser, main


def test_help_lists_registered_commands(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert "gazeguide" in out


def test_no_command_prints_help_and_returns_2(capsys):
    assert main([]) == 2


def test_unknown_command_exits_2():
    proc = subprocess.run(
        [sys.executable, "-m", "app", "no-such-command"], capture_output=True, text=True
    )
    assert proc.returncode == 2
    assert "invalid choice" in proc.stderr


def test_parser_builds():
    assert build_parser().prog == "gazeguide"
