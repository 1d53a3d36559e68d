"""CSV records: every malformed case has its own message; write/read round trip."""

import re

import numpy as np
import pytest

from damperwatch.datasets import DatasetSpec, export_csv, generate, open_dataset
from damperwatch.datasets.csvio import GRAVITY, read_csv, write_csv
from damperwatch.exceptions import DamperwatchError, InputDataError, SamplingRateError
from damperwatch.records import Record

FS = 200.0
N = 4000  # 20 s


def _table(n=N, fs=FS, points=("B", "B11", "B12", "B21", "B22"), seed=0):
    rng = np.random.default_rng(seed)
    return np.arange(n) / fs, rng.normal(0.0, 1.0, (len(points), n)), points


def _csv(path, header, rows):
    path.write_text(header + "\n" + "\n".join(rows) + "\n")
    return path


def _good_rows(n=N, fs=FS, transform=None):
    t, acc, _ = _table(n, fs)
    rows = []
    for k in range(n):
        values = [t[k], *acc[:, k]]
        if transform:
            values = transform(k, values)
        rows.append(",".join(str(v) for v in values))
    return rows


HEADER = "time_s,B,B11,B12,B21,B22"


def _set(k_bad, column, value):
    def transform(k, values):
        if k == k_bad:
            values = list(values)
            values[column] = value
        return values
    return transform


def _case(tmp_path, name):
    """Write malformed case ``name``; return (path, read_csv kwargs)."""
    p = tmp_path / f"{name}.csv"
    if name == "missing":
        return tmp_path / "nope.csv", {}
    if name == "directory":
        return tmp_path, {}
    if name == "empty":
        p.write_text("")
    elif name == "comments_only":
        p.write_text("# speed 140 km/h\n\n")
    elif name == "binary":
        p.write_bytes(b"\x7fELF\x02\x01\x01\x00" + bytes(24))  # an executable
    elif name == "hdf5":
        p.write_bytes(b"\x89HDF\r\n\x1a\n" + bytes(100))
    elif name == "nul_flood":
        p.write_bytes(b"\x00" * 100_000)
    elif name == "utf16":
        p.write_text(HEADER + "\n" + "\n".join(_good_rows(n=10)), encoding="utf-16")
    elif name == "utf16_no_bom":
        p.write_text(HEADER + "\n" + "\n".join(_good_rows(n=10)), encoding="utf-16-le")
    elif name == "latin1":
        p.write_text("# Messfahrt \xe4\n" + HEADER + "\n" + "\n".join(_good_rows()),
                     encoding="latin-1")
    elif name == "device":
        return "/dev/zero", {}
    elif name == "long_garbage_cell":
        _csv(p, HEADER, _good_rows(transform=_set(3, 2, "x" * 100_000)))
    elif name == "skip_leaves_too_little":
        _csv(p, HEADER, _good_rows())
        return p, {"analysis_start": 15.0}
    elif name == "no_header":
        _csv(p, _good_rows()[0], _good_rows()[1:])
    elif name == "semicolons":
        p.write_text("time_s;B;B11\n0;0,1;0,2\n")
    elif name == "tabs":
        p.write_text("time_s\tB\tB11\n0\t0.1\t0.2\n")
    elif name == "unknown_column":
        _csv(p, "time_s,B,acc_x", ["0,1,2"])
    elif name == "mapping_not_in_file":
        _csv(p, HEADER, _good_rows())
        return p, {"columns": {"acc_front": "B11"}}
    elif name == "duplicate_column":
        _csv(p, "time_s,B11,B11", ["0,1,2"])
    elif name == "no_acceleration":
        _csv(p, "time_s", ["0", "0.005"])
    elif name == "missing_required":
        _csv(p, "time_s,B,B11", ["0,1,2"])
        return p, {"required": ("B11", "B21")}
    elif name == "no_time_no_fs":
        _csv(p, "B,B11", ["1,2", "3,4"])
    elif name == "header_only":
        p.write_text(HEADER + "\n")
    elif name == "non_numeric":
        _csv(p, HEADER, _good_rows(transform=_set(3, 2, "abc")))
    elif name == "empty_cell":
        _csv(p, HEADER, _good_rows(transform=_set(3, 2, "")))
    elif name == "ragged_row":
        rows = _good_rows()
        rows[5] = "0.025,1,2,3"
        _csv(p, HEADER, rows)
    elif name == "nan":
        _csv(p, HEADER, _good_rows(transform=_set(7, 4, "nan")))
    elif name == "inf":
        _csv(p, HEADER, _good_rows(transform=_set(7, 4, "inf")))
    elif name == "time_not_increasing":
        _csv(p, HEADER, _good_rows(transform=_set(10, 0, 0.02)))
    elif name == "time_uneven":
        _csv(p, HEADER, _good_rows(transform=lambda k, v: [v[0] * (1 + 0.2 * (k > 2000)), *v[1:]]))
    elif name == "fs_disagrees":
        _csv(p, HEADER, _good_rows())
        return p, {"fs": 500.0}
    elif name == "fs_too_low":
        _csv(p, HEADER, _good_rows(n=400, fs=20.0))
    elif name == "fs_too_low_for_speed":
        # 80 Hz: enough for the frame modes (60 Hz), not for 3 m waves at 250 km/h.
        _csv(p, HEADER, _good_rows(n=1600, fs=80.0))
        return p, {"speed_kmh": 250.0}
    elif name == "too_short":
        _csv(p, HEADER, _good_rows(n=400))
    elif name == "absurd_magnitude":
        _csv(p, HEADER, _good_rows(transform=_set(100, 3, 812.0)))
    elif name == "g_with_gravity":
        _csv(p, HEADER, _good_rows(transform=lambda k, v: [v[0], *(x * 0.05 + 1.0
                                                                   for x in v[1:])]))
    elif name == "gravity_in_ms2":
        _csv(p, HEADER, _good_rows(transform=lambda k, v: [v[0], *(x + GRAVITY for x in v[1:])]))
    elif name == "offset":
        _csv(p, HEADER, _good_rows(transform=lambda k, v: [v[0], *(x + 3.0 for x in v[1:])]))
    elif name == "dead_channel":
        _csv(p, HEADER, _good_rows(transform=lambda k, v: [*v[:3], 0.0, *v[4:]]))
    elif name == "bad_units":
        _csv(p, HEADER, _good_rows())
        return p, {"units": "mm/s2"}
    return p, {}


CASES = {
    "missing": (InputDataError, "does not exist"),
    "directory": (InputDataError, "is a directory"),
    "empty": (InputDataError, "is empty; expected a header line"),
    "comments_only": (InputDataError, "is empty; expected a header line"),
    "binary": (InputDataError, "holds NUL bytes: a binary file"),
    "hdf5": (InputDataError, "is an HDF5 file .* damperwatch dataset export"),
    "nul_flood": (InputDataError, "holds NUL bytes: a binary file"),
    "utf16": (InputDataError, "is UTF-16 text; save it as UTF-8"),
    "utf16_no_bom": (InputDataError, "is UTF-16 text; save it as UTF-8"),
    "latin1": (InputDataError, "is not UTF-8 text .*Latin-1"),
    "device": (InputDataError, "is not a regular file"),
    "long_garbage_cell": (InputDataError, r"line 5, column 'B11': 'xxxx.*\.\.\.' is not a number"),
    "skip_leaves_too_little": (InputDataError, r"only 5 s remain after the 15 s lead-in"),
    "no_header": (InputDataError, "has no header: line 1 holds numbers"),
    "semicolons": (InputDataError, "separates its columns with semicolons"),
    "tabs": (InputDataError, r"separates its columns with tabs.*sep='\\t'"),
    "unknown_column": (InputDataError, r"unknown column\(s\) \['acc_x'\]"),
    "mapping_not_in_file": (InputDataError, r"\['acc_front'\] given in columns= are not in"),
    "duplicate_column": (InputDataError, r"more than one column for \['B11'\]"),
    "no_acceleration": (InputDataError, "has no acceleration column"),
    "missing_required": (InputDataError, r"lacks required column\(s\) \['B21'\]"),
    "no_time_no_fs": (InputDataError, "has no time_s column; give the sampling rate"),
    "header_only": (InputDataError, "has a header but no data rows"),
    "non_numeric": (InputDataError, "line 5, column 'B11': 'abc' is not a number"),
    "empty_cell": (InputDataError, "line 5, column 'B11' is empty"),
    "ragged_row": (InputDataError, "line 7 has 4 fields but the header has 6"),
    "nan": (InputDataError, r"line 9, column 'B21' is nan \(NaN or infinite\)"),
    "inf": (InputDataError, r"line 9, column 'B21' is inf \(NaN or infinite\)"),
    "time_not_increasing": (InputDataError,
                            "time_s is not increasing: line 12 has t = 0.02 s after t = 0.045 s"),
    "time_uneven": (InputDataError, "time_s is unevenly spaced"),
    "fs_disagrees": (InputDataError, "gives a sampling rate of 200 Hz but fs = 500 Hz"),
    "fs_too_low": (SamplingRateError, r"sampled at 20 Hz, too low .* frame modes"),
    "fs_too_low_for_speed": (SamplingRateError, r"track excitation up to 23\.1 Hz"),
    "too_short": (InputDataError, "lasts 2 s .* at least 15 s"),
    "absurd_magnitude": (InputDataError, "reaches 812 m/s.2 .* not a bogie-frame acceleration"),
    "g_with_gravity": (InputDataError, "looks like g with gravity"),
    "gravity_in_ms2": (InputDataError, "gravity is included"),
    "offset": (InputDataError, "static offset"),
    "dead_channel": (InputDataError, "column 'B12' is constant"),
    "bad_units": (InputDataError, "units must be"),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_each_malformed_file_gets_its_own_message(tmp_path, name):
    error, message = CASES[name]
    path, kwargs = _case(tmp_path, name)
    with pytest.raises(error, match=message) as info:
        read_csv(path, **kwargs)
    # The message names the problem once, on one line.
    assert "\n" not in str(info.value)
    assert len(str(info.value)) < 400  # one readable line, whatever the file holds
    # No other case's message fits this one: each problem is told apart.
    others = [m for n, (_, m) in CASES.items() if m != message]
    assert not any(re.search(m, str(info.value)) for m in others)


def test_write_read_round_trip_is_exact_in_float32_and_keeps_speed_and_lead_in(tmp_path):
    _, acc, points = _table()
    rec = Record(acc, FS, points, 140.0, 4.5)
    path = tmp_path / "rec.csv"
    write_csv(rec, path)
    back = read_csv(path, speed_kmh=140.0, analysis_start=4.5)
    assert back.channels == points and back.fs == pytest.approx(FS, rel=1e-9)
    assert back.speed_kmh == 140.0 and back.analysis_start == 4.5
    np.testing.assert_allclose(back.accelerations, acc, rtol=1e-8, atol=1e-12)
    assert back.rms() == pytest.approx(rec.rms(), rel=1e-8)


def test_blank_comment_and_indented_lines_inside_the_data(tmp_path):
    # Lines that are not data are skipped wherever they are, indented rows are data,
    # and an error still names the file's own line number.
    rows = _good_rows()
    clean = read_csv(_csv(tmp_path / "clean.csv", HEADER, rows), speed_kmh=140.0)
    odd = [*rows[:100], "", "   ", "# a note", "  # an indented note", *rows[100:]]
    odd[200] = "  " + odd[200]
    back = read_csv(_csv(tmp_path / "odd.csv", HEADER, odd), speed_kmh=140.0)
    assert back.accelerations.tobytes() == clean.accelerations.tobytes()
    odd[300] = odd[300].replace(",", ";", 1)  # file line 302: the header is line 1
    with pytest.raises(InputDataError, match="line 302 has 5 fields"):
        read_csv(_csv(tmp_path / "bad.csv", HEADER, odd), speed_kmh=140.0)


def test_exported_dataset_record_reads_back_identical(tmp_path):
    spec = DatasetSpec(corners=("21",), levels=(0.0,), length=1000.0)
    ds_path = generate(spec, tmp_path / "ds.h5")
    out = tmp_path / "rec1.csv"
    exported = export_csv(ds_path, 1, out)
    back = read_csv(out, speed_kmh=exported.speed_kmh, analysis_start=exported.analysis_start)
    with open_dataset(ds_path) as ds:
        stored = ds.record(1)
    # 9 significant digits round-trip float32 exactly.
    assert np.array_equal(back.accelerations.astype(np.float32),
                          stored.accelerations.astype(np.float32))
    assert back.rms() == pytest.approx(stored.rms(), rel=1e-7)
    with pytest.raises(DamperwatchError, match="already exists"):
        export_csv(ds_path, 1, out)


def test_subsets_mapping_units_and_sampling_rate_without_time(tmp_path):
    _, acc, _ = _table(points=("B11", "B22"))
    p = tmp_path / "mapped.csv"
    rows = [f"{a:.9g},{b:.9g},21.5" for a, b in (acc.T / GRAVITY)]
    p.write_text("\ufeff# logger export\r\nfront_left,rear_right,temp_C\r\n" + "\r\n".join(rows))
    rec = read_csv(p, fs=FS, columns={"front_left": "B11", "rear_right": "B22", "temp_C": None},
                   units="g")
    assert rec.channels == ("B11", "B22") and rec.fs == FS and rec.n_samples == N
    np.testing.assert_allclose(rec.accelerations, acc, rtol=1e-8, atol=1e-8)


def test_remove_mean_accepts_gravity(tmp_path):
    path, _ = _case(tmp_path, "gravity_in_ms2")
    rec = read_csv(path, remove_mean=True)
    assert np.all(np.abs(rec.accelerations.mean(axis=1)) < 1e-9)
    assert rec.metadata["mean_removed"]
