"""``gazeguide gaze detect``: CSV in, labels out, errors with line numbers."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from app.cli import main
from app.gaze.fixation import LABEL_NAMES, FixationFilter, final_labels_of, label_recording
from app.gaze.synthetic import REMOTE_60HZ, generate_recording


def write_rows(path, header, rows):
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        w.writerows(rows)


def read_out(path):
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["t_s", "label"]
    return rows[1:]


def test_detect_matches_library_and_reports_rate(tmp_path, capsys):
    rec = generate_recording(REMOTE_60HZ, duration_s=20.0, seed=5)
    rows = []
    for t, x, y, v in zip(rec.t_s, rec.x_px, rec.y_px, rec.valid, strict=True):
        xs = "" if not v else repr(float(x))
        ys = "" if not v else repr(float(y))
        rows.append([repr(float(t)), xs, ys, "ignored"])
    src, out = tmp_path / "in.csv", tmp_path / "out.csv"
    write_rows(src, ["t_s", "x_px", "y_px", "pupil"], rows)
    geo = ["--screen-px", "1920", "1080", "--screen-cm", "53.1", "29.9", "--distance-cm", "60"]
    assert main(["gaze", "detect", str(src), "-o", str(out), *geo]) == 0
    got = read_out(out)
    assert [r[0] for r in got] == [r[0] for r in rows]  # times copied as written
    x = np.where(rec.valid, rec.x_px, np.nan)
    y = np.where(rec.valid, rec.y_px, np.nan)
    want = label_recording(rec.t_s, x, y, geometry=rec.geometry)
    assert [r[1] for r in got] == [LABEL_NAMES[c] for c in want]
    # ... which are the online push() path's final labels
    f = FixationFilter(geometry=rec.geometry)
    pushed = [
        f.push(a, b, c) for a, b, c in zip(rec.t_s.tolist(), x.tolist(), y.tolist(), strict=True)
    ]
    assert [r[1] for r in got] == final_labels_of(pushed)
    assert {r[1] for r in got} == {"fixation", "saccade", "lost"}
    assert "samples/s" in capsys.readouterr().err


def test_validity_columns_and_empty_cells(tmp_path):
    src, out = tmp_path / "in.csv", tmp_path / "out.csv"
    rows = [
        ["0.000", "100", "100", "1", "1"],
        ["0.0165", "101", "100", "1", "1"],
        ["0.033", "100", "101", "1", "0"],  # one eye lost: not valid
        ["0.05", "", "", "1", "1"],  # empty cell: lost
        ["0.0667", "100", "100", "true", "TRUE"],
    ]
    write_rows(src, ["t_s", "x_px", "y_px", "left_valid", "right_valid"], rows)
    assert main(["gaze", "detect", str(src), "-o", str(out)]) == 0
    assert [r[1] for r in read_out(out)] == ["saccade", "fixation", "lost", "lost", "fixation"]


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("t_s,x_px,y_px\n0.0,1,1\n0.1,abc,1\n", "line 3: x_px: not a number"),
        ("t_s,x_px\n0.0,1\n", "line 1: header lacks column(s) y_px"),
        ("t_s,x_px,y_px\n0.0,1,1\n0.1,1\n", "line 3: expected at least 3 columns"),
        ("t_s,x_px,y_px\n,1,1\n", "line 2: t_s: not a number"),
        ("t_s,x_px,y_px\ninf,1,1\n", "line 2: t_s must be finite"),
        ("t_s,x_px,y_px,valid\n0.0,1,1,maybe\n", "line 2: column 'valid'"),
        ("", "line 1: empty file"),
    ],
)
def test_malformed_files_give_line_numbers_and_exit_2(tmp_path, capsys, content, message):
    src = tmp_path / "bad.csv"
    src.write_text(content)
    assert main(["gaze", "detect", str(src), "-o", str(tmp_path / "o.csv")]) == 2
    assert message in capsys.readouterr().err


def test_rows_out_of_time_order_are_lost_and_cost_only_themselves(tmp_path, capsys):
    rec = generate_recording(REMOTE_60HZ, duration_s=10.0, seed=7)
    rows = [
        [repr(float(t)), repr(float(x)) if v else "", repr(float(y)) if v else ""]
        for t, x, y, v in zip(rec.t_s, rec.x_px, rec.y_px, rec.valid, strict=True)
    ]
    clean, glitched, out_clean, out = (tmp_path / n for n in ("c.csv", "g.csv", "oc", "o"))
    write_rows(clean, ["t_s", "x_px", "y_px"], rows)
    assert main(["gaze", "detect", str(clean), "-o", str(out_clean)]) == 0
    want = [r[1] for r in read_out(out_clean)]
    bad = [list(r) for r in rows]
    bad[100][0] = repr(float(rec.t_s[100]) + 5.0)  # a clock glitch ahead ...
    bad[300][0] = repr(float(rec.t_s[300]) - 5.0)  # ... and one behind
    write_rows(glitched, ["t_s", "x_px", "y_px"], bad)
    capsys.readouterr()
    assert main(["gaze", "detect", str(glitched), "-o", str(out)]) == 0
    err = capsys.readouterr().err
    assert "2 row(s) out of time order, labelled lost: line(s) 102, 302" in err
    got = read_out(out)
    assert [r[0] for r in got] == [r[0] for r in bad]  # times still copied as written
    labels = [r[1] for r in got]
    assert labels[100] == labels[300] == "lost"
    # a lost row leaves the filter's state untouched: every other row is labelled as in
    # the file without the glitches, where those two rows are lost samples too
    rows_lost = [list(r) for r in rows]
    rows_lost[100][1:] = rows_lost[300][1:] = ["", ""]
    write_rows(clean, ["t_s", "x_px", "y_px"], rows_lost)
    assert main(["gaze", "detect", str(clean), "-o", str(out_clean)]) == 0
    assert labels == [r[1] for r in read_out(out_clean)]
    assert sum(a != b for a, b in zip(labels, want, strict=True)) < 10


def test_float_validity_cells_and_a_clock_not_in_seconds(tmp_path, capsys):
    src, out = tmp_path / "in.csv", tmp_path / "out.csv"
    src.write_text(
        "t_s,x_px,y_px,valid\r\n0,100,100,1.0\r\n16.7,101,100,1.0\r\n"
        "33.3,100,101,0.0\r\n50,100,100,nan\r\n66.7,100,100,1.0\r\n"
    )
    assert main(["gaze", "detect", str(src), "-o", str(out)]) == 0
    assert [r[1] for r in read_out(out)][2:4] == ["lost", "lost"]
    err = capsys.readouterr().err
    assert "median sample interval 16.7 s: t_s must be in seconds" in err


def test_partial_geometry_and_missing_file_are_errors(tmp_path, capsys):
    src = tmp_path / "in.csv"
    src.write_text("t_s,x_px,y_px\n0,1,1\n")
    assert (
        main(["gaze", "detect", str(src), "-o", str(tmp_path / "o"), "--screen-px", "10", "10"])
        == 2
    )
    assert "go together" in capsys.readouterr().err
    assert main(["gaze", "detect", str(tmp_path / "nope.csv"), "-o", str(tmp_path / "o")]) == 2
    assert "cannot read" in capsys.readouterr().err


def test_synth_then_detect_round_trip(tmp_path, capsys):
    rec_csv, out = tmp_path / "rec.csv", tmp_path / "out.csv"
    assert main(["gaze", "synth", str(rec_csv), "--duration-s", "10", "--seed", "3"]) == 0
    assert "SIMULATED" in capsys.readouterr().err
    geo = ["--screen-px", "1920", "1080", "--screen-cm", "53.1", "29.9", "--distance-cm", "60"]
    assert main(["gaze", "detect", str(rec_csv), "-o", str(out), *geo]) == 0
    with open(rec_csv, newline="") as fh:
        truth = [r["true_label"] for r in csv.DictReader(fh)]
    got = [r[1] for r in read_out(out)]
    assert len(got) == len(truth)
    agree = np.mean(
        [(g == "fixation") == (t == "fixation") for g, t in zip(got, truth, strict=True)]
    )
    assert agree > 0.8
