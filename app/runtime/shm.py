"""The latest-state snapshot in shared memory: one writer (the core process), any number
of readers (console, bench readers), a seqlock, a fixed layout of float64s.

Layout of the block: ``seq`` (uint64; odd while the writer is inside), then
``N_FIXED`` float64 fields, then the loop stats (``MAX_LOOPS`` x 5), then ``qpos``
(``max_nq`` float64, the first ``nq`` used), then a small UTF-8 text area (JSON of the
strings and exact integers: faults, warnings, failure reason, loop names, the scene
seed) that is rewritten only when it changes. Readers copy the whole block and retry
when ``seq`` changed under them, so nothing is pickled per frame and no reader can stall
the writer.

Fixed sizes never overflow: a text that does not fit in ``TEXT_BYTES`` is shortened
(long strings cut, the last entries of long lists left out and counted) and stays valid
JSON; an integer too large for a float64 travels in the text, never as a float. A reader
that cannot get a consistent copy within its budget (the writer preempted mid-write, or
killed there) skips that frame: it returns the last snapshot it decoded, counted in
``skipped``, and never raises.
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import time
from multiprocessing import shared_memory

import numpy as np

from app.runtime.api import LoopStats, Snapshot

TASKS = ("grasping", "cutting")
MODES = ("none", "guidance", "boundary")
TRIAL_STATES = ("idle", "running", "succeeded", "failed", "stopped", "paused", "aborted")
OPERATORS = ("simulated", "person")
MAX_LOOPS = 6
TEXT_BYTES = 8192
MAX_TEXT_ITEM_CHARS = 300  # one fault or warning, when the text must be shortened
READ_BUDGET_S = 0.02  # a reader's time for one consistent copy before it skips the frame

log = logging.getLogger("app.runtime.shm")

# (name, width) of the fixed float fields, in order.
_FIELDS = (
    ("t_s", 1),
    ("simulated", 1),
    ("task", 1),
    ("mode", 1),
    ("intent_adjusted", 1),
    ("trial_state", 1),
    ("trial_number", 1),
    ("trial_elapsed_s", 1),
    ("attempts", 1),
    ("gaze_px", 2),
    ("gaze_valid", 1),
    ("fixating", 1),
    ("p_intent", 1),
    ("confidence", 1),
    ("scaled_confidence", 1),
    ("guidance_gain", 1),
    ("target_world_m", 3),
    ("tool_world_m", 3),
    ("stylus_world_m", 3),
    ("proxy_world_m", 3),
    ("force_device_n", 3),
    ("guidance_force_world_n", 3),
    ("boundary_set", 3),
    ("boundary_rendered", 3),
    ("approach_axis_world", 3),
    ("estop", 1),
    ("intent_model_synthetic", 1),
    ("n_loops", 1),
    ("nq", 1),
    ("text_len", 1),
    ("holding", 1),
    ("gaze_samples", 1),  # extra["gaze_samples"]: processed so far
    ("operator", 1),  # extra["operator"]: index in OPERATORS
)
_OFF: dict[str, slice] = {}
_o = 0
for _n, _w in _FIELDS:
    _OFF[_n] = slice(_o, _o + _w)
    _o += _w
N_FIXED = _o
_BKEYS = ("bottom_radius_m", "height_m", "wall_angle_deg")


def block_size(max_nq: int) -> int:
    return 8 + 8 * (N_FIXED + MAX_LOOPS * 5 + max_nq) + TEXT_BYTES


def _vec(v, n):
    if v is None:
        return [math.nan] * n
    return [float(x) for x in v]


def _short(text: object, n: int) -> object:
    if isinstance(text, str) and len(text) > n:
        return text[: n - 3] + "..."
    return text


def _fit_text(meta: dict, limit: int = TEXT_BYTES) -> bytes:
    """``meta`` as JSON of at most ``limit`` bytes, shortened when needed: strings cut,
    then the tails of the fault and warning lists left out (one entry says how many),
    then the intent model's details. Always valid JSON that keeps the loop names."""
    text = json.dumps(meta).encode()
    if len(text) <= limit:
        return text
    m = dict(meta)
    for k in ("faults", "warnings"):
        m[k] = [_short(x, MAX_TEXT_ITEM_CHARS) for x in m.get(k, [])]
    m["failure_reason"] = _short(m.get("failure_reason"), MAX_TEXT_ITEM_CHARS)
    text = json.dumps(m).encode()
    for k in ("warnings", "faults"):
        items = list(m[k])
        kept = len(items)
        while len(text) > limit and kept > 0:
            kept -= 1
            m[k] = [*items[:kept], f"... {len(items) - kept} more (snapshot text full)"]
            text = json.dumps(m).encode()
    if len(text) > limit:
        im = m.get("intent_model")
        m["intent_model"] = {"name": _short(im.get("name"), 100)} if isinstance(im, dict) else None
        text = json.dumps(m).encode()
    if len(text) > limit:  # only the loop names left: the frame must still decode
        m = {"faults": ["snapshot text full"], "loops": m.get("loops", [])[:MAX_LOOPS]}
        m["loops"] = [_short(x, 40) for x in m["loops"]]
        text = json.dumps(m).encode()
    return text


def _attach(name: str) -> shared_memory.SharedMemory:
    """Open an existing block without registering it with the resource tracker: only
    the creator may unlink it (Python 3.11 registers every attach, and a spawned child
    shares its parent's tracker, so an unregister here would drop the creator's entry)."""
    from multiprocessing import resource_tracker

    real = resource_tracker.register
    resource_tracker.register = lambda *a, **k: None
    try:
        return shared_memory.SharedMemory(name=name)
    finally:
        resource_tracker.register = real


def create_block(*, max_nq: int = 64) -> shared_memory.SharedMemory:
    """A zeroed block for one writer and any readers (the creator unlinks it)."""
    shm = shared_memory.SharedMemory(create=True, size=block_size(max_nq))
    shm.buf[:8] = bytes(8)
    return shm


class SnapshotWriter:
    """Writes into a block (creates one unless ``name`` is given); ``write(snapshot)``
    publishes atomically. One writer per block."""

    def __init__(self, *, max_nq: int = 64, name: str | None = None) -> None:
        self.max_nq = max_nq
        self._owner = name is None
        if self._owner:
            self.shm = create_block(max_nq=max_nq)
        else:
            self.shm = _attach(name)
        self.name = self.shm.name
        buf = self.shm.buf
        self._seq = np.ndarray((1,), dtype=np.uint64, buffer=buf, offset=0)
        if int(self._seq[0]) % 2:
            # A writer died mid-write (one writer per block: it is gone); even again, or
            # every frame of this writer would look mid-write to the readers.
            self._seq[0] += 1
        nf = N_FIXED + MAX_LOOPS * 5 + max_nq
        self._f = np.ndarray((nf,), dtype=np.float64, buffer=buf, offset=8)
        self._text_off = 8 + 8 * nf
        self._last_text = b""
        self._scratch = np.zeros(nf)

    def write(self, s: Snapshot) -> None:
        f = self._scratch
        o = _OFF
        f[o["t_s"]] = s.t_s
        f[o["simulated"]] = s.simulated
        f[o["task"]] = TASKS.index(s.task)
        f[o["mode"]] = MODES.index(s.mode)
        f[o["intent_adjusted"]] = s.intent_adjusted
        f[o["trial_state"]] = TRIAL_STATES.index(s.trial_state)
        f[o["trial_number"]] = s.trial_number
        f[o["trial_elapsed_s"]] = s.trial_elapsed_s
        f[o["attempts"]] = s.attempts
        f[o["gaze_px"]] = _vec(s.gaze_px, 2)
        f[o["gaze_valid"]] = s.gaze_valid
        f[o["fixating"]] = s.fixating
        f[o["p_intent"]] = s.p_intent
        f[o["confidence"]] = s.confidence
        f[o["scaled_confidence"]] = s.scaled_confidence
        f[o["guidance_gain"]] = s.guidance_gain
        for k in (
            "target_world_m",
            "tool_world_m",
            "stylus_world_m",
            "proxy_world_m",
            "force_device_n",
            "guidance_force_world_n",
            "approach_axis_world",
        ):
            f[o[k]] = _vec(getattr(s, k), 3)
        f[o["boundary_set"]] = [s.boundary_set[k] for k in _BKEYS]
        f[o["boundary_rendered"]] = [s.boundary_rendered[k] for k in _BKEYS]
        f[o["estop"]] = s.estop
        f[o["intent_model_synthetic"]] = s.intent_model_synthetic
        ex = s.extra
        f[o["holding"]] = bool(ex.get("holding", False))
        f[o["gaze_samples"]] = ex.get("gaze_samples", 0)
        op = ex.get("operator", "simulated")
        f[o["operator"]] = OPERATORS.index(op) if op in OPERATORS else 0
        loops = s.loops[:MAX_LOOPS]
        f[o["n_loops"]] = len(loops)
        for i, lp in enumerate(loops):
            b = N_FIXED + 5 * i
            f[b : b + 5] = (lp.rate_hz, lp.measured_hz, lp.period_p99_ms, lp.overruns, 0.0)
        nq = 0
        if s.qpos is not None:
            nq = min(len(s.qpos), self.max_nq)
            qb = N_FIXED + 5 * MAX_LOOPS
            f[qb : qb + nq] = s.qpos[:nq]
        f[o["nq"]] = nq
        seed = ex.get("scene_seed")
        text = _fit_text(
            {
                "faults": list(s.faults),
                "warnings": list(s.extra.get("warnings", ())),
                "failure_reason": s.failure_reason,
                "loops": [lp.name for lp in loops],
                "intent_model": s.extra.get("intent_model"),
                # in the text, exact: a float64 holds integers exactly only up to 2**53
                "scene_seed": None if seed is None else int(seed),
            }
        )
        f[o["text_len"]] = len(text)
        # seqlock: odd while writing
        self._seq[0] += 1
        self._f[:] = f
        if text != self._last_text:
            self.shm.buf[self._text_off : self._text_off + len(text)] = text
            self._last_text = text
        self._seq[0] += 1

    def close(self) -> None:
        self._seq = self._f = None  # release the views, or the block cannot close
        with contextlib.suppress(Exception):
            self.shm.close()
        if self._owner:
            with contextlib.suppress(FileNotFoundError):
                self.shm.unlink()


class SnapshotReader:
    """Attaches to a writer's block by name; ``read()`` -> Snapshot (or None before the
    first write)."""

    def __init__(self, name: str, *, max_nq: int = 64) -> None:
        self.shm = _attach(name)
        self.max_nq = max_nq
        buf = self.shm.buf
        self._seq = np.ndarray((1,), dtype=np.uint64, buffer=buf, offset=0)
        nf = N_FIXED + MAX_LOOPS * 5 + max_nq
        self._f = np.ndarray((nf,), dtype=np.float64, buffer=buf, offset=8)
        self._text_off = 8 + 8 * nf
        self.retries = 0
        self.skipped = 0  # frames left out (no consistent copy within the budget)
        self._last_seq = -1
        self._last_snap: Snapshot | None = None

    def read_raw(self, *, timeout_s: float = READ_BUDGET_S) -> tuple[int, np.ndarray, bytes] | None:
        """``(seq, floats, text)`` of one consistent copy; None before the first write.
        Raises TimeoutError when no consistent copy came within ``timeout_s``
        (:meth:`read` skips the frame then)."""
        end = time.monotonic() + timeout_s
        tries = 0
        while True:
            s1 = int(self._seq[0])
            if s1 == 0:
                return None
            if s1 % 2 == 0:
                f = self._f.copy()
                n = min(max(int(f[_OFF["text_len"]][0]), 0), TEXT_BYTES)
                text = bytes(self.shm.buf[self._text_off : self._text_off + n])
                if int(self._seq[0]) == s1:
                    return s1, f, text
            self.retries += 1
            tries += 1
            if time.monotonic() > end:
                raise TimeoutError("snapshot writer stuck mid-write")
            if tries % 16 == 0:
                time.sleep(0)  # on a busy machine the writer may need this core

    def read(self) -> Snapshot | None:
        """The latest snapshot; the same object again while nothing new was written (so
        ``snap is last`` tells a poller that nothing changed)."""
        if self._last_snap is not None and int(self._seq[0]) == self._last_seq:
            return self._last_snap
        try:
            raw = self.read_raw()
            if raw is None:
                return None
            seq, f, text = raw
            snap = self._decode(f, text)
        except (TimeoutError, ValueError, IndexError, KeyError, TypeError) as exc:
            # mid-write too long, or a frame that does not decode: skip it, never raise
            self.skipped += 1
            if self.skipped == 1 or self.skipped % 1000 == 0:
                log.warning("snapshot frame skipped (%d so far): %r", self.skipped, exc)
            return self._last_snap
        self._last_seq, self._last_snap = seq, snap
        return snap

    def _decode(self, f: np.ndarray, text: bytes) -> Snapshot:
        meta = json.loads(text.decode() or "{}")
        o = _OFF

        def one(k):
            return float(f[o[k]][0])

        def vec(k):
            v = tuple(float(x) for x in f[o[k]])
            return None if any(math.isnan(x) for x in v) else v

        loops = []
        for i, name in enumerate(meta.get("loops", [])[: int(one("n_loops"))]):
            b = N_FIXED + 5 * i
            r, m, p, ov, _ = (float(x) for x in f[b : b + 5])
            loops.append(LoopStats(name, r, m, p, int(ov)))
        nq = int(one("nq"))
        qb = N_FIXED + 5 * MAX_LOOPS
        tool = tuple(float(x) for x in f[o["tool_world_m"]])
        return Snapshot(
            t_s=one("t_s"),
            simulated=bool(one("simulated")),
            task=TASKS[int(one("task"))],
            mode=MODES[int(one("mode"))],
            intent_adjusted=bool(one("intent_adjusted")),
            trial_state=TRIAL_STATES[int(one("trial_state"))],
            trial_number=int(one("trial_number")),
            trial_elapsed_s=one("trial_elapsed_s"),
            attempts=int(one("attempts")),
            failure_reason=meta.get("failure_reason"),
            gaze_px=vec("gaze_px"),
            gaze_valid=bool(one("gaze_valid")),
            fixating=bool(one("fixating")),
            p_intent=one("p_intent"),
            confidence=one("confidence"),
            scaled_confidence=one("scaled_confidence"),
            guidance_gain=one("guidance_gain"),
            target_world_m=vec("target_world_m"),
            tool_world_m=tool,
            stylus_world_m=tuple(float(x) for x in f[o["stylus_world_m"]]),
            proxy_world_m=tuple(float(x) for x in f[o["proxy_world_m"]]),
            force_device_n=tuple(float(x) for x in f[o["force_device_n"]]),
            guidance_force_world_n=tuple(float(x) for x in f[o["guidance_force_world_n"]]),
            boundary_set=dict(zip(_BKEYS, (float(x) for x in f[o["boundary_set"]]), strict=True)),
            boundary_rendered=dict(
                zip(_BKEYS, (float(x) for x in f[o["boundary_rendered"]]), strict=True)
            ),
            approach_axis_world=tuple(float(x) for x in f[o["approach_axis_world"]]),
            estop=bool(one("estop")),
            faults=tuple(meta.get("faults", ())),
            loops=tuple(loops),
            qpos=f[qb : qb + nq].copy() if nq else None,
            intent_model_synthetic=bool(one("intent_model_synthetic")),
            extra=self._extra(meta, one),
        )

    @staticmethod
    def _extra(meta: dict, one) -> dict:
        ex = {
            "warnings": tuple(meta.get("warnings", ())),
            "holding": bool(one("holding")),
            "gaze_samples": int(one("gaze_samples")),
            "operator": OPERATORS[int(one("operator"))],
        }
        seed = meta.get("scene_seed")
        if isinstance(seed, int):
            ex["scene_seed"] = seed
        if isinstance(meta.get("intent_model"), dict):
            ex["intent_model"] = meta["intent_model"]
        return ex

    def close(self) -> None:
        self._seq = self._f = None  # release the views, or the block cannot close
        with contextlib.suppress(Exception):
            self.shm.close()
