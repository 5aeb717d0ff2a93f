"""Logging set-up for every gazeguide process: stderr always, a file only when asked.

:func:`configure_logging` is called once per process (the CLI's ``main``, and the
``spawn``-ed core and recorder processes). A log file is written only when given
(``gazeguide --log-file PATH``, or ``GAZEGUIDE_LOG_FILE`` in the environment, which
the CLI sets so the child processes append to the same file); nothing is ever written
into the working directory unasked.

Under load the same warning can come thousands of times a second (a stuck reader, a
removed GUI handle). :class:`RepeatFilter` lets the first one of a kind through, holds
back the same message for ``window_s`` and then says how many it held back; a traceback
is printed once per kind, later ones as a one-line message.
"""

from __future__ import annotations

import logging
import os
import sys
import threading
import time
from pathlib import Path

LOG_FILE_ENV = "GAZEGUIDE_LOG_FILE"
LOG_LEVEL_ENV = "GAZEGUIDE_LOG_LEVEL"
_VERDICT = "gazeguide_repeat_verdict"  # set on a record once judged
_MAX_KINDS = 2000  # kinds remembered (bounded memory whatever the messages)


class RepeatFilter(logging.Filter):
    """Hold back repeats of one kind of record (same logger, level, message and
    exception type) for ``window_s``; tracebacks once per kind. One instance may sit on
    several handlers: each record is judged once."""

    def __init__(self, window_s: float = 10.0, clock=time.monotonic) -> None:
        super().__init__()
        self.window_s = window_s
        self._clock = clock
        self._lock = threading.Lock()
        self._kinds: dict[tuple, list] = {}  # kind -> [window start, held back]
        self._traced: set[tuple] = set()

    @staticmethod
    def _kind(record: logging.LogRecord) -> tuple:
        exc = record.exc_info[0].__name__ if record.exc_info and record.exc_info[0] else None
        return (record.name, record.levelno, record.getMessage(), exc)

    def filter(self, record: logging.LogRecord) -> bool:
        seen = getattr(record, _VERDICT, None)
        if seen is not None:  # another handler of ours judged this record already
            return seen
        with self._lock:
            verdict = self._judge(record)
        setattr(record, _VERDICT, verdict)
        return verdict

    def _judge(self, record: logging.LogRecord) -> bool:
        kind = self._kind(record)
        now = self._clock()
        entry = self._kinds.get(kind)
        if entry is not None and now - entry[0] < self.window_s:
            entry[1] += 1
            return False
        held = entry[1] if entry is not None else 0
        if len(self._kinds) >= _MAX_KINDS and entry is None:
            self._kinds.pop(next(iter(self._kinds)))
        self._kinds[kind] = [now, 0]
        if held:
            record.msg = f"{record.msg} [and {held} more like it in {self.window_s:.0f} s]"
        if record.exc_info:
            if kind in self._traced:
                record.msg = f"{record.msg} (traceback as logged before)"
                record.exc_info, record.exc_text = None, None
            else:
                self._traced.add(kind)
        return True


_installed: list[logging.Handler] = []


def configure_logging(
    *, level: str | None = None, file: str | Path | None = None, process: str | None = None
) -> Path | None:
    """Send this process's logs to stderr (and to ``file``, or ``$GAZEGUIDE_LOG_FILE``,
    when given), with repeats held back. Returns the log file's path, if any. Calling it
    again replaces what it installed before."""
    root = logging.getLogger()
    for h in _installed:
        root.removeHandler(h)
        h.close()
    _installed.clear()
    level = (level or os.environ.get(LOG_LEVEL_ENV) or "INFO").upper()
    if level not in logging.getLevelNamesMapping():
        raise ValueError(f"log level {level!r}: one of DEBUG, INFO, WARNING, ERROR")
    path = Path(file) if file else None
    if path is None and os.environ.get(LOG_FILE_ENV):
        path = Path(os.environ[LOG_FILE_ENV])
    tag = f"{process} " if process else ""
    fmt = logging.Formatter(f"%(asctime)s [{tag}%(levelname)s] %(name)s: %(message)s")
    repeat = RepeatFilter()
    handlers: list[logging.Handler] = [logging.StreamHandler(sys.stderr)]
    if path is not None:
        path = path.expanduser().resolve()
        path.parent.mkdir(parents=True, exist_ok=True)
        handlers.append(logging.FileHandler(path, mode="a", encoding="utf-8"))
        os.environ[LOG_FILE_ENV] = str(path)  # the spawned core and recorder append here
    os.environ[LOG_LEVEL_ENV] = level
    for h in handlers:
        h.setFormatter(fmt)
        h.addFilter(repeat)
        root.addHandler(h)
        _installed.append(h)
    root.setLevel(level)
    return path
