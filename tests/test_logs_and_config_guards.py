"""Config and log hardening: a YAML key given twice and a recordings folder leaving the
working directory are refused at load with the key and file named; logs go to stderr,
to a file only when asked, and repeats (tracebacks above all) are held back."""

from __future__ import annotations

import logging
import os
import sys

import pytest

from app.config.base import ConfigError, read_yaml
from app.config.logs import LOG_FILE_ENV, RepeatFilter, configure_logging
from app.runtime.config import RuntimeConfig
from app.system.config import load_system_config


def test_duplicate_key_is_refused_naming_key_file_and_line(tmp_path):
    f = tmp_path / "runtime.yaml"
    f.write_text("haptic_rate_hz: 1000\nrecording:\n  dir: runs\n  dir: /tmp/else\n")
    with pytest.raises(ConfigError) as err:
        read_yaml(f)
    msg = str(err.value)
    assert str(f) in msg and "duplicate key 'dir'" in msg and "line 4" in msg


def test_duplicate_key_refused_by_the_system_loader_folder_and_file(tmp_path):
    (tmp_path / "sim.yaml").write_text("{}\n")
    (tmp_path / "runtime.yaml").write_text("task: grasping\ntask: cutting\n")
    with pytest.raises(ConfigError, match="duplicate key 'task'"):
        load_system_config(tmp_path)
    one = tmp_path / "all.yaml"
    one.write_text("runtime: {}\nsim: {}\nruntime: {task: cutting}\n")
    with pytest.raises(ConfigError, match=r"all\.yaml.*duplicate key 'runtime'"):
        load_system_config(one)


def test_shipped_configs_have_no_duplicate_keys():
    assert load_system_config("configs") == load_system_config()


def test_yaml_merge_keys_still_work(tmp_path):
    f = tmp_path / "x.yaml"
    f.write_text("base: &b {a: 1, b: 2}\nuse:\n  <<: *b\n  b: 3\n")
    assert read_yaml(f)["use"] == {"a": 1, "b": 3}


@pytest.mark.parametrize("path", ["..", "../runs", "runs/../../elsewhere", "./../x"])
def test_recordings_folder_leaving_the_working_directory_is_refused(path):
    with pytest.raises(ConfigError, match="leaves the working directory"):
        load_system_config(None, [f"runtime.recording.dir={path}"])


@pytest.mark.parametrize("path", ["runs", "data/runs", "runs/../other", "/tmp/gazeguide-runs"])
def test_recordings_folder_inside_or_absolute_is_accepted(path):
    assert RuntimeConfig(recording={"dir": path}).recording.dir == path


def test_repeat_filter_holds_back_repeats_and_tracebacks():
    now = [0.0]
    f = RepeatFilter(window_s=10.0, clock=lambda: now[0])

    def rec(msg, exc=False):
        r = logging.LogRecord("x", logging.WARNING, __file__, 1, msg, None, None)
        if exc:
            try:
                raise TimeoutError("snapshot writer stuck mid-write")
            except TimeoutError:
                r.exc_info = sys.exc_info()
        return r

    assert f.filter(rec("stuck", exc=True))
    passed = sum(f.filter(rec("stuck", exc=True)) for _ in range(1000))
    assert passed == 0
    assert f.filter(rec("something else"))
    now[0] = 11.0
    later = rec("stuck", exc=True)
    assert f.filter(later)  # after the window: once more, with the count, no traceback
    assert "1000 more like it" in later.getMessage() and later.exc_info is None


def test_one_record_judged_once_across_handlers():
    f = RepeatFilter()
    r = logging.LogRecord("x", logging.WARNING, __file__, 1, "m", None, None)
    assert f.filter(r) and f.filter(r)  # the second handler sees the same verdict


def test_no_log_file_unless_asked(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv(LOG_FILE_ENV, raising=False)
    try:
        assert configure_logging(process="t") is None
        logging.getLogger("app.test").warning("to stderr only")
        assert "to stderr only" in capsys.readouterr().err
        assert list(tmp_path.iterdir()) == []  # nothing in the working directory
        path = configure_logging(file=tmp_path / "logs" / "g.log", process="t")
        logging.getLogger("app.test").warning("to the file too")
        assert "to the file too" in path.read_text()
        assert os.environ[LOG_FILE_ENV] == str(path)  # spawned children append there
    finally:
        monkeypatch.delenv(LOG_FILE_ENV, raising=False)
        configure_logging()


def test_cli_log_file_option(tmp_path, monkeypatch):
    from app.cli import main

    monkeypatch.delenv(LOG_FILE_ENV, raising=False)
    log = tmp_path / "cli.log"
    try:
        assert main(["--log-file", str(log), "devices", "list"]) == 0
        logging.getLogger("app.test").warning("after the cli set-up")
        assert "after the cli set-up" in log.read_text()
    finally:
        monkeypatch.delenv(LOG_FILE_ENV, raising=False)
        configure_logging()
