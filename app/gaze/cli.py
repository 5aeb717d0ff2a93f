"""``gazeguide gaze detect IN.csv -o OUT.csv``: label a recording offline.

Input: CSV with a header row naming at least ``t_s,x_px,y_px`` (seconds, screen px); an
empty x or y cell is a lost sample. Optional validity columns: ``valid`` or both
``left_valid`` and ``right_valid`` (1/0, true/false; valid = both eyes tracked); other
columns are ignored; a validity cell may also be a number (nonzero: valid, as pandas
writes ``1.0``). Output: ``t_s,label`` per input row, the time copied as written,
label in {fixation, saccade, lost}: the final labels of the online filter's ``push()``
path (each sample's label one valid sample later; computed here by its batch twin, which
gives the same labels bit for bit) with the defaults of ``configs/gaze.yaml``; only the
screen geometry is needed (``--screen-px/--screen-cm/--distance-cm``: thresholds in deg;
without it they are in screen px). Samples per second go to stderr. A malformed file is
an error naming its line; exit code 2. Rows out of time order (a tracker's clock glitch)
are no error: the fewest rows that leave the rest in order are labelled ``lost``, with a
warning naming them. A median sample interval over 0.1 s gets a warning too (is ``t_s``
in seconds?).
"""

from __future__ import annotations

import argparse
import bisect
import csv
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from app.config.base import ConfigError
from app.gaze.fixation import LABEL_NAMES, filter_recording
from app.gaze.geometry import ScreenGeometry

_TRUE = {"1", "true", "t", "yes", "y"}
_FALSE = {"0", "false", "f", "no", "n"}


class InputError(ValueError):
    """The input file is malformed (the message names the line)."""


def _parse_bool(text: str, *, line: int, column: str) -> bool:
    low = text.strip().lower()
    if low in _TRUE:
        return True
    if low in _FALSE or low == "":
        return False
    try:
        number = float(low)  # 1.0 / 0.0 / nan, as a float column is written
    except ValueError:
        raise InputError(
            f"line {line}: column {column!r}: expected 1/0 or true/false, got {text!r}"
        ) from None
    return math.isfinite(number) and number != 0.0


@dataclass(frozen=True, slots=True)
class GazeCsv:
    """A gaze CSV as read: the time strings as written, t_s, x_px, y_px, valid, and the
    line numbers of the rows left out of time order (``valid`` is False there)."""

    t_txt: list[str]
    t_s: np.ndarray
    x_px: np.ndarray
    y_px: np.ndarray
    valid: np.ndarray
    out_of_order_lines: list[int]


def in_time_order(t_s: np.ndarray) -> np.ndarray:
    """The largest set of rows whose times do not decrease (a longest non-decreasing
    subsequence): one glitched time, early or late, costs only its own row, not every row
    after it."""
    n = t_s.size
    keep = np.ones(n, dtype=bool)
    if n < 2 or not np.any(np.diff(t_s) < 0):
        return keep
    tails: list[float] = []  # smallest last time of a kept run of each length
    tail_row: list[int] = []
    parent = np.full(n, -1, dtype=np.int64)
    for i, t in enumerate(t_s.tolist()):
        k = bisect.bisect_right(tails, t)
        if k == len(tails):
            tails.append(t)
            tail_row.append(i)
        else:
            tails[k] = t
            tail_row[k] = i
        parent[i] = tail_row[k - 1] if k else -1
    keep[:] = False
    i = tail_row[-1]
    while i >= 0:
        keep[i] = True
        i = int(parent[i])
    return keep


def read_recording(path: Path) -> GazeCsv:
    """Read a gaze CSV (rows out of time order come back invalid, their times raised to
    the latest kept time before them, so that the filter sees order)."""
    try:
        fh = open(path, newline="", encoding="utf-8-sig")  # noqa: SIM115 (closed below)
    except OSError as exc:
        raise InputError(f"cannot read {path}: {exc.strerror}") from None
    with fh:
        reader = csv.reader(fh)
        try:
            header = next(reader)
        except StopIteration:
            raise InputError("line 1: empty file, expected a header with t_s,x_px,y_px") from None
        except csv.Error as exc:
            raise InputError(f"line 1: {exc}") from None
        names = [h.strip() for h in header]
        missing = [c for c in ("t_s", "x_px", "y_px") if c not in names]
        if missing:
            raise InputError(f"line 1: header lacks column(s) {', '.join(missing)} (got {names})")
        it, ix, iy = names.index("t_s"), names.index("x_px"), names.index("y_px")
        valid_cols = []
        if "valid" in names:
            valid_cols = [names.index("valid")]
        elif "left_valid" in names and "right_valid" in names:
            valid_cols = [names.index("left_valid"), names.index("right_valid")]
        need = max([it, ix, iy, *valid_cols]) + 1
        t_txt: list[str] = []
        t: list[float] = []
        x: list[float] = []
        y: list[float] = []
        v: list[bool] = []
        lines: list[int] = []
        try:
            for row in reader:
                line = reader.line_num
                if not row or (len(row) == 1 and not row[0].strip()):
                    continue  # blank line
                if len(row) < need:
                    raise InputError(
                        f"line {line}: expected at least {need} columns, got {len(row)}"
                    )
                ts = row[it].strip()
                try:
                    tv = float(ts)
                except ValueError:
                    raise InputError(f"line {line}: t_s: not a number: {ts!r}") from None
                if not math.isfinite(tv):
                    raise InputError(f"line {line}: t_s must be finite, got {ts!r}")
                lines.append(line)
                coords = []
                for col, idx in (("x_px", ix), ("y_px", iy)):
                    cell = row[idx].strip()
                    if cell == "" or cell.lower() in ("nan", "na"):
                        coords.append(math.nan)
                        continue
                    try:
                        coords.append(float(cell))
                    except ValueError:
                        raise InputError(f"line {line}: {col}: not a number: {cell!r}") from None
                ok = all(_parse_bool(row[i], line=line, column=names[i]) for i in valid_cols)
                t_txt.append(ts)
                t.append(tv)
                x.append(coords[0])
                y.append(coords[1])
                v.append(ok)
        except csv.Error as exc:
            raise InputError(f"line {reader.line_num}: {exc}") from None
    t_arr, valid = np.array(t), np.array(v, dtype=bool)
    keep = in_time_order(t_arr)
    if not keep.all():
        valid &= keep
        t_arr = np.maximum.accumulate(np.where(keep, t_arr, -np.inf))
        t_arr[np.isneginf(t_arr)] = t_arr[keep][0]  # rows before the first kept one
    left_out = [lines[i] for i in np.flatnonzero(~keep).tolist()]
    return GazeCsv(t_txt, t_arr, np.array(x), np.array(y), valid, left_out)


def _geometry(args: argparse.Namespace, config) -> ScreenGeometry | None:
    given = [args.screen_px is not None, args.screen_cm is not None, args.distance_cm is not None]
    if any(given) and not all(given):
        raise InputError("--screen-px, --screen-cm and --distance-cm go together (give all three)")
    if all(given):
        try:
            return ScreenGeometry(
                width_px=int(args.screen_px[0]),
                height_px=int(args.screen_px[1]),
                width_cm=float(args.screen_cm[0]),
                height_cm=float(args.screen_cm[1]),
                distance_cm=float(args.distance_cm),
            )
        except ValueError as exc:
            raise InputError(str(exc)) from None
    return config.geometry()


def cmd_detect(args: argparse.Namespace) -> int:
    from app.gaze.config import load_gaze_config

    try:
        config = load_gaze_config(args.config, args.set or ())
        geometry = _geometry(args, config)
        t0 = time.perf_counter()
        rec = read_recording(Path(args.input))
        t1 = time.perf_counter()
        result = filter_recording(
            rec.t_s, rec.x_px, rec.y_px, rec.valid,
            config=config.fixation.to_config(), geometry=geometry,
        )  # fmt: skip
        t2 = time.perf_counter()
    except (InputError, ConfigError) as exc:
        print(f"gazeguide gaze detect: error: {args.input}: {exc}", file=sys.stderr)
        return 2
    for warning in input_warnings(rec):
        print(f"gazeguide gaze detect: warning: {args.input}: {warning}", file=sys.stderr)
    t_txt = rec.t_txt
    names = LABEL_NAMES
    score = None
    if args.truth_column:
        try:
            truth = read_truth_column(Path(args.input), args.truth_column)
        except InputError as exc:
            print(f"gazeguide gaze detect: error: {args.input}: {exc}", file=sys.stderr)
            return 2
        score = truth_agreement([names[c] for c in result.labels.tolist()], truth)
    try:
        with open(args.output, "w", newline="") as fh:
            fh.write("t_s,label\n")
            fh.writelines(
                f"{ts},{names[c]}\n" for ts, c in zip(t_txt, result.labels.tolist(), strict=True)
            )
    except OSError as exc:
        print(
            f"gazeguide gaze detect: error: cannot write {args.output}: {exc.strerror}",
            file=sys.stderr,
        )
        return 2
    t3 = time.perf_counter()
    n = len(t_txt)
    counts = np.bincount(result.labels, minlength=3)
    unit = "deg" if geometry is not None else "px"
    print(
        f"gaze detect: {n} samples ({counts[0]} fixation, {counts[1]} saccade, {counts[2]} lost; "
        f"thresholds in {unit}); filter {n / max(t2 - t1, 1e-9):,.0f} samples/s, "
        f"end to end {n / max(t3 - t0, 1e-9):,.0f} samples/s",
        file=sys.stderr,
    )
    if score is not None:
        print(f"against {args.truth_column!r}: {score}", file=sys.stderr)
    return 0


def input_warnings(rec: GazeCsv) -> list[str]:
    """What the user should know about a file that was read: rows out of time order (now
    ``lost``) and a sample interval too long for seconds."""
    out = []
    if rec.out_of_order_lines:
        shown = ", ".join(str(n) for n in rec.out_of_order_lines[:5])
        more = len(rec.out_of_order_lines) - 5
        out.append(
            f"{len(rec.out_of_order_lines)} row(s) out of time order, labelled lost: line(s) "
            f"{shown}{f' and {more} more' if more > 0 else ''} (a file that joins recordings "
            "whose clocks restart should be split)"
        )
    steps = np.diff(rec.t_s)
    steps = steps[steps > 0]
    if steps.size and float(np.median(steps)) > 0.1:
        out.append(
            f"median sample interval {float(np.median(steps)):g} s: t_s must be in seconds "
            "(a tracker at 10 Hz or more has intervals under 0.1 s)"
        )
    return out


def read_truth_column(path: Path, column: str) -> list[str]:
    """The ``column`` of a gaze CSV, one entry per data row (blank lines skipped, as
    :func:`read_recording` does)."""
    with open(path, newline="", encoding="utf-8-sig") as fh:
        reader = csv.reader(fh)
        names = [h.strip() for h in next(reader)]
        if column not in names:
            raise InputError(f"line 1: no column {column!r} to score against (got {names})")
        i = names.index(column)
        return [
            row[i].strip().lower()
            for row in reader
            if row and not (len(row) == 1 and not row[0].strip())
        ]


def truth_agreement(labels: list[str], truth: list[str]) -> str:
    """How often the labels match the truth, overall and per true class ('blink' counts
    as 'lost'): a line for stderr."""
    truth = ["lost" if t == "blink" else t for t in truth]
    hits = [a == b for a, b in zip(labels, truth, strict=True)]
    parts = [f"{100.0 * sum(hits) / max(len(hits), 1):.1f}% of {len(hits)} samples agree"]
    for cls in sorted(set(truth)):
        idx = [k for k, t in enumerate(truth) if t == cls]
        got = sum(hits[k] for k in idx)
        parts.append(f"{cls} {100.0 * got / len(idx):.1f}% (n={len(idx)})")
    return "; ".join(parts)


def cmd_synth(args: argparse.Namespace) -> int:
    from app.gaze.synthetic import PROFILES, TRUE_BLINK, TRUE_FIXATION, generate_recording

    if not (0.0 < args.duration_s <= 3600.0):
        print(
            f"gazeguide gaze synth: error: --duration-s {args.duration_s}: use 0 < s <= 3600",
            file=sys.stderr,
        )
        return 2
    if not (0 <= args.seed < 2**31):
        print(f"gazeguide gaze synth: error: --seed {args.seed}: use 0..2^31-1", file=sys.stderr)
        return 2
    try:
        rec = generate_recording(PROFILES[args.profile], duration_s=args.duration_s, seed=args.seed)
    except ValueError as exc:
        print(f"gazeguide gaze synth: error: {exc}", file=sys.stderr)
        return 2
    try:
        _write_synth(args.output, rec, {TRUE_FIXATION: "fixation", TRUE_BLINK: "blink"})
    except OSError as exc:
        print(
            f"gazeguide gaze synth: error: cannot write {args.output}: {exc.strerror}",
            file=sys.stderr,
        )
        return 2
    g = rec.geometry
    print(
        f"gaze synth: SIMULATED recording, {rec.t_s.size} samples ({args.profile}, seed "
        f"{args.seed}); screen {g.width_px}x{g.height_px} px, {g.width_cm}x{g.height_cm} cm at "
        f"{g.distance_cm} cm",
        file=sys.stderr,
    )
    return 0


def _write_synth(output: str, rec, names: dict) -> None:
    with open(output, "w", newline="") as fh:
        fh.write("t_s,x_px,y_px,left_valid,right_valid,true_label\n")
        for t, x, y, lv, rv, c in zip(
            rec.t_s.tolist(),
            rec.x_px.tolist(),
            rec.y_px.tolist(),
            rec.left_valid.tolist(),
            rec.right_valid.tolist(),
            rec.truth.tolist(),
            strict=True,
        ):
            xs = "" if math.isnan(x) else f"{x:.3f}"
            ys = "" if math.isnan(y) else f"{y:.3f}"
            fh.write(f"{t:.6f},{xs},{ys},{int(lv)},{int(rv)},{names.get(c, 'saccade')}\n")


def register(subparsers) -> None:
    gaze = subparsers.add_parser("gaze", help="gaze tools (fixation detection)")
    sub = gaze.add_subparsers(dest="gaze_command", metavar="GAZE_COMMAND")
    gaze.set_defaults(func=lambda a: (gaze.print_help(), 2)[1])
    p = sub.add_parser(
        "detect",
        help="label each sample of a gaze CSV as fixation/saccade/lost",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("input", metavar="IN.csv", help="columns t_s,x_px,y_px (+ optional validity)")
    p.add_argument("-o", "--output", metavar="OUT.csv", required=True, help="columns t_s,label")
    p.add_argument("--screen-px", nargs=2, type=int, metavar=("W", "H"), help="screen resolution")
    p.add_argument("--screen-cm", nargs=2, type=float, metavar=("W", "H"), help="screen size (cm)")
    p.add_argument("--distance-cm", type=float, metavar="D", help="eye-to-screen distance (cm)")
    p.add_argument("--config", metavar="PATH", help="gaze config YAML (default: built-in defaults)")
    p.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="override, e.g. fixation.saccade_speed_k=4",
    )
    p.add_argument(
        "--truth-column",
        metavar="NAME",
        default=None,
        help="score the labels against this column of IN.csv (fixation/saccade/lost; "
        "blink counts as lost), e.g. true_label of 'gaze synth': agreement to stderr",
    )
    p.set_defaults(func=cmd_detect)
    q = sub.add_parser(
        "synth",
        help="write a simulated recording with ground truth (CSV) to try 'detect' on",
        description="Write a SIMULATED gaze recording: t_s,x_px,y_px,left_valid,"
        "right_valid,true_label (fixation/saccade/blink). Score detect against it with "
        "'gaze detect OUT.csv -o LABELS.csv --truth-column true_label'.",
    )
    q.add_argument("output", metavar="OUT.csv", help="the CSV to write")
    q.add_argument(
        "--profile",
        choices=("remote-60Hz", "lab-500Hz"),
        default="remote-60Hz",
        help="the simulated tracker: a 60 Hz remote tracker or a 500 Hz lab tracker "
        "(rate, noise, blinks; default remote-60Hz)",
    )
    q.add_argument(
        "--duration-s", type=float, default=60.0, help="length in seconds, 0 < s <= 3600"
    )
    q.add_argument("--seed", type=int, default=0, help="random seed, 0..2^31-1 (default 0)")
    q.set_defaults(func=cmd_synth)
