"""Readers and the folder loader of core.recordings (SPEC §2): real files, no mocks."""

from __future__ import annotations

import io
import json
import os
import pickle
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from core.recordings import (
    LABELS_FILE,
    RATE_TOLERANCE,
    Dataset,
    Event,
    Recording,
    RecordingError,
    Table,
    load_folder,
    load_recording,
    read_csv,
    read_npz,
    read_table,
    write_folder,
)
from core.recordings.folder import write_csv

# --------------------------------------------------------------------------- helpers


def npz_bytes(**arrays) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def assert_located(exc: RecordingError, file, row=None, column=None, field=None) -> None:
    """The error's attributes are exactly the expected location, and its message names it."""
    assert (exc.file, exc.row, exc.column, exc.field) == (file, row, column, field), str(exc)
    message = str(exc)
    assert message.startswith(f"{file}"), message
    if row is not None:
        assert f"row {row}" in message
    if column is not None:
        assert f"column {column!r}" in message
    if field is not None:
        assert f"field {field}" in message


def csv_text(header: str, rows) -> bytes:
    return (header + "\n" + "\n".join(",".join(str(v) for v in r) for r in rows) + "\n").encode()


def uniform_csv(n: int = 50, rate: float = 100.0, channels=("fx", "fy"), time: str = "t",
                t0: float = 0.0, seed: int = 0) -> bytes:
    rng = np.random.default_rng(seed)
    data = rng.standard_normal((n, len(channels)))
    scale = 1000.0 if time == "timestamp" else 1.0
    times = (t0 + np.arange(n) / rate) * scale
    header = ",".join(([time] if time else []) + list(channels))
    rows = [([repr(float(times[i]))] if time else []) + [repr(float(v)) for v in data[i]]
            for i in range(n)]
    return csv_text(header, rows)


# --------------------------------------------------------------------------- CSV: malformed

T3 = "t,a,b\n0,1,2\n0.01,3,4\n0.02,5,6\n"

# (id, content, sample_rate_hz, expected location: row, column, field)
CSV_CASES = [
    ("nan-cell", b"t,a,b\n0,1,2\n0.01,nan,4\n", None, dict(row=2, column="a")),
    ("inf-cell", b"t,a,b\n0,1,2\n0.01,3,4\n0.02,5,-Inf\n", None, dict(row=3, column="b")),
    ("overflow-cell", b"a,b\n1e400,2\n", 10, dict(row=1, column="a")),
    ("nan-in-time", b"t,a\n0,1\nNaN,2\n", None, dict(row=2, column="t")),
    ("ragged-short", b"t,a,b\n0,1,2\n0.01,3\n", None, dict(row=2)),
    ("ragged-long", b"a,b\n1,2,\n", 10, dict(row=1)),
    ("non-numeric", b"t,a,b\n0,1,2\n0.01,3,4\n0.02,5,abc\n", None, dict(row=3, column="b")),
    ("non-numeric-python-float-syntax", b"a\n1\n1_000\n", 10, dict(row=2, column="a")),
    ("empty-cell", b"a,b,c\n1,,3\n", 10, dict(row=1, column="b")),
    ("nul-byte", b"a\n1\n2\x003\n", 10, dict(row=2, column="a")),
    ("blank-line-inside", b"a,b\n1,2\n\n3,4\n", 10, dict(row=2)),
    ("first-problem-wins", b"a,b\n1,2\n3\n5,x\n", 10, dict(row=2)),
    ("time-not-increasing", b"t,a\n0,1\n0.01,1\n0.01,1\n", None, dict(row=3, column="t")),
    ("time-decreasing-ms", b"timestamp,a\n10,1\n20,1\n15,1\n", None,
     dict(row=3, column="timestamp")),
    ("time-non-uniform", b"t,a\n0,1\n1,1\n2,1\n3,1\n4.5,1\n", None, dict(row=5, column="t")),
    ("time-gap-just-above-tolerance",
     csv_text("t,a", [(f"{v:.6f}", 1) for v in [0, 0.01, 0.02, 0.03 + 0.00011, 0.04]]),
     None, dict(row=4, column="t")),
    ("duplicate-channel", b"t,a,b,a\n0,1,2,3\n", 10, dict(column="a")),
    ("duplicate-time-column", b"t,a,t\n0,1,2\n", 10, dict(column="t")),
    ("two-time-columns", b"t,timestamp,a\n0,0,1\n", 10, dict(column="timestamp")),
    ("blank-header-name", b"a,,b\n1,2,3\n", 10, dict(column="#2")),
    ("whitespace-header-name", b"a, \t,b\n1,2,3\n", 10, dict(column="#2")),
    ("empty-file", b"", 10, {}),
    ("whitespace-only-file", b"\r\n  \n\n", 10, {}),
    ("header-only", b"t,a,b\n", 10, {}),
    ("header-only-no-newline", b"a,b", 10, {}),
    ("no-channel-columns", b"t\n0\n0.01\n", None, {}),
    ("no-header-numeric-first-row", b"1,2\n3,4\n", 10, {}),
    ("header-unterminated-quote", b'"a,b\n1,2\n', 10, {}),
    ("undecodable-cell", b"a,b\n1,2\n3,\xff\xfe\n", 10, dict(row=2, column="b")),
    ("latin1-cell", "a,b\n1,2\n3,4\n5,6é\n".encode("latin-1"), 10, dict(row=3, column="b")),
    ("undecodable-header", b"a,\xe9\n1,2\n", 10, {}),
    ("no-rate-no-time", b"a,b\n1,2\n3,4\n", None, dict(field="sample_rate_hz")),
    ("rate-disagrees", T3.encode(), 50, dict(field="sample_rate_hz")),
    ("rate-negative", T3.encode(), -100, dict(field="sample_rate_hz")),
    ("rate-nan", T3.encode(), float("nan"), dict(field="sample_rate_hz")),
    ("rate-not-a-number", T3.encode(), "100", dict(field="sample_rate_hz")),
    ("single-sample-time-no-rate", b"t,a\n5,1\n", None, dict(field="sample_rate_hz")),
]


@pytest.mark.parametrize(("content", "rate", "where"), [c[1:] for c in CSV_CASES],
                         ids=[c[0] for c in CSV_CASES])
def test_malformed_csv_is_located(tmp_path, content, rate, where):
    path = tmp_path / "rec.csv"
    path.write_bytes(content)
    for source in (path, content, io.BytesIO(content)):
        with pytest.raises(RecordingError) as info:
            read_csv(source, file="rec.csv", sample_rate_hz=rate)
        assert_located(info.value, "rec.csv", **where)


def test_unknown_suffix_and_unreadable_path(tmp_path):
    with pytest.raises(RecordingError) as info:
        read_table(b"a\n1\n", file="rec.txt", sample_rate_hz=1)
    assert_located(info.value, "rec.txt")
    with pytest.raises(RecordingError) as info:
        read_csv(tmp_path / "missing.csv", file="missing.csv", sample_rate_hz=1)
    assert_located(info.value, "missing.csv")


def test_slow_pass_stays_precise_on_a_large_file():
    n = 30_000
    good = uniform_csv(n, rate=1000.0, channels=("a", "b", "c"))
    content = good.rstrip(b"\n") + b"\n" + b"30.0,1,2,oops\n"
    with pytest.raises(RecordingError) as info:
        read_csv(content, file="big.csv")
    assert_located(info.value, "big.csv", row=n + 1, column="c")


# --------------------------------------------------------------------------- NPZ: malformed

D = np.arange(12.0).reshape(6, 2)


def _object_npz() -> bytes:
    buf = io.BytesIO()
    np.savez(buf, data=np.array([[1.0, None]], dtype=object))
    return buf.getvalue()


def _npy() -> bytes:
    buf = io.BytesIO()
    np.save(buf, D)
    return buf.getvalue()


def _corrupt_crc() -> bytes:
    raw = bytearray(npz_bytes(data=D))
    start = raw.index(b"\x93NUMPY") + 140  # inside data.npy's payload (stored, not deflated)
    raw[start] ^= 0xFF
    return bytes(raw)


def _raw_member() -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        zf.writestr("data", b"not an npy payload")
    return buf.getvalue()


def _with_t(t):
    return npz_bytes(data=D, t=np.asarray(t, dtype=float))


def _with_nan():
    d = D.copy()
    d[3, 1] = np.nan
    return npz_bytes(data=d)


NPZ_CASES = [
    ("missing-data", npz_bytes(x=D), 10, dict(field="data")),
    ("object-array", _object_npz(), 10, dict(field="data")),
    ("pickle", pickle.dumps({"data": D}), 10, {}),
    ("garbage", b"this is not a zip archive", 10, {}),
    ("empty", b"", 10, {}),
    ("single-npy", _npy(), 10, {}),
    ("truncated-zip", npz_bytes(data=D)[:200], 10, {}),
    ("bad-crc", _corrupt_crc(), 10, dict(field="data")),
    ("raw-member", _raw_member(), 10, dict(field="data")),
    ("data-1d", npz_bytes(data=D[:, 0]), 10, dict(field="data")),
    ("data-3d", npz_bytes(data=D.reshape(3, 2, 2)), 10, dict(field="data")),
    ("data-strings", npz_bytes(data=np.array([["a", "b"]])), 10, dict(field="data")),
    ("data-complex", npz_bytes(data=D.astype(complex)), 10, dict(field="data")),
    ("data-bool", npz_bytes(data=D > 3), 10, dict(field="data")),
    ("data-no-rows", npz_bytes(data=np.zeros((0, 2))), 10, dict(field="data")),
    ("data-no-columns", npz_bytes(data=np.zeros((5, 0))), 10, dict(field="data")),
    ("data-nan", _with_nan(), 10, dict(row=4, column="ch1")),
    ("channels-wrong-length", npz_bytes(data=D, channels=np.array(["a"])), 10,
     dict(field="channels")),
    ("channels-numeric", npz_bytes(data=D, channels=np.array([1, 2])), 10,
     dict(field="channels")),
    ("channels-duplicate", npz_bytes(data=D, channels=np.array(["a", "a"])), 10,
     dict(column="a")),
    ("channels-blank", npz_bytes(data=D, channels=np.array(["a", " "])), 10,
     dict(field="channels", column="#2")),
    ("t-wrong-length", _with_t(np.arange(5) / 10), None, dict(field="t")),
    ("t-strings", npz_bytes(data=D, t=np.array(list("abcdef"))), None, dict(field="t")),
    ("t-not-increasing", _with_t([0, 1, 2, 2, 3, 4]), None, dict(row=4, field="t")),
    ("t-non-uniform", _with_t([0, 1, 2, 3, 4, 5.5]), None, dict(row=6, field="t")),
    ("t-nan", _with_t([0, 1, np.nan, 3, 4, 5]), None, dict(row=3, field="t")),
    ("t-rate-disagrees", _with_t(np.arange(6) / 10), 20, dict(field="sample_rate_hz")),
    ("no-t-no-rate", npz_bytes(data=D), None, dict(field="sample_rate_hz")),
]


@pytest.mark.parametrize(("content", "rate", "where"), [c[1:] for c in NPZ_CASES],
                         ids=[c[0] for c in NPZ_CASES])
def test_malformed_npz_is_located(tmp_path, content, rate, where):
    path = tmp_path / "rec.npz"
    path.write_bytes(content)
    for source in (path, content, io.BytesIO(content)):
        with pytest.raises(RecordingError) as info:
            read_table(source, file="rec.npz", sample_rate_hz=rate)
        assert_located(info.value, "rec.npz", **where)


# --------------------------------------------------------------------------- labels.json

N_A = 50  # samples of a.csv (t column, 100 Hz) and b.csv (no time column)


def make_folder(path: Path) -> Path:
    path.mkdir(parents=True, exist_ok=True)
    (path / "a.csv").write_bytes(uniform_csv(N_A, rate=100.0, seed=1))
    (path / "b.csv").write_bytes(uniform_csv(N_A, rate=100.0, time="", seed=2))
    (path / "c.npz").write_bytes(npz_bytes(data=np.ones((N_A, 2)),
                                           channels=np.array(["fx", "fy"])))
    (path / "other.csv").write_bytes(uniform_csv(N_A, rate=100.0, channels=("p", "q")))
    (path / "fast.csv").write_bytes(uniform_csv(N_A, rate=200.0))
    (path / "bad.csv").write_bytes(b"t,fx,fy\n0,1,2\n0.01,1,x\n")
    (path / "dir.csv").mkdir(exist_ok=True)
    return path


def entry(file="a.csv", group="g1", events=None, **extra):
    e = {"file": file, "group": group, "events": [] if events is None else events}
    e.update(extra)
    return e


def ev(label="snap", **where):
    return {"label": label, **where}


# (id, labels.json content (JSON-able or raw bytes), expected file, expected location)
LABEL_CASES = [
    ("invalid-json", b"[{", LABELS_FILE, {}),
    ("not-utf8", b'[{"file": "\xff"}]', LABELS_FILE, {}),
    ("too-many-digits", b'[{"file": "a.csv", "group": "g", "events": [{"label": "s", '
     b'"index": ' + b"9" * 5000 + b"}]}]", LABELS_FILE, {}),
    ("deeply-nested", b"[" * 100_000 + b"]" * 100_000, LABELS_FILE, {}),
    ("not-a-list", {"file": "a.csv"}, LABELS_FILE, {}),
    ("empty-list", [], LABELS_FILE, {}),
    ("entry-not-object", [entry(), 3], LABELS_FILE, dict(field="[1]")),
    ("missing-file", [{"group": "g", "events": []}], LABELS_FILE, dict(field="[0].file")),
    ("missing-group", [{"file": "a.csv", "events": []}], LABELS_FILE, dict(field="[0].group")),
    ("unknown-key", [entry(evnts=[])], LABELS_FILE, dict(field="[0].evnts")),
    ("file-not-string", [entry(file=["a.csv"])], LABELS_FILE, dict(field="[0].file")),
    ("file-empty", [entry(file="")], LABELS_FILE, dict(field="[0].file")),
    ("group-not-string", [entry(group=3)], LABELS_FILE, dict(field="[0].group")),
    ("group-blank", [entry(group="  ")], LABELS_FILE, dict(field="[0].group")),
    ("rate-string", [entry(sample_rate_hz="100")], LABELS_FILE,
     dict(field="[0].sample_rate_hz")),
    ("rate-bool", [entry(sample_rate_hz=True)], LABELS_FILE, dict(field="[0].sample_rate_hz")),
    ("rate-zero", [entry(sample_rate_hz=0)], LABELS_FILE, dict(field="[0].sample_rate_hz")),
    ("rate-nan-literal", b'[{"file": "a.csv", "group": "g", "events": [], '
     b'"sample_rate_hz": NaN}]', LABELS_FILE, dict(field="[0].sample_rate_hz")),
    ("events-not-list", [entry(events={"label": "snap", "index": 1})], LABELS_FILE,
     dict(field="[0].events")),
    ("events-string", [entry(events="snap")], LABELS_FILE, dict(field="[0].events")),
    ("event-not-object", [entry(), entry("b.csv", events=[7], sample_rate_hz=100)],
     LABELS_FILE, dict(field="[1].events[0]")),
    ("event-neither", [entry(events=[ev(index=1), ev()])], LABELS_FILE,
     dict(field="[0].events[1]")),
    ("event-both-disagree", [entry(events=[ev(index=1, t=0.016)])], LABELS_FILE,
     dict(field="[0].events[0]")),
    ("event-no-label", [entry(events=[{"index": 1}])], LABELS_FILE,
     dict(field="[0].events[0].label")),
    ("event-label-number", [entry(events=[ev(label=1, index=1)])], LABELS_FILE,
     dict(field="[0].events[0].label")),
    ("event-attribute-not-scalar", [entry(events=[ev(index=1, idx=[2])])], LABELS_FILE,
     dict(field="[0].events[0].idx")),
    ("index-float", [entry(events=[ev(index=1.0)])], LABELS_FILE,
     dict(field="[0].events[0].index")),
    ("index-bool", [entry(events=[ev(index=True)])], LABELS_FILE,
     dict(field="[0].events[0].index")),
    ("t-string", [entry(events=[ev(t="0.1")])], LABELS_FILE, dict(field="[0].events[0].t")),
    ("t-infinite", b'[{"file": "a.csv", "group": "g", "events": [{"label": "s", '
     b'"t": Infinity}]}]', LABELS_FILE, dict(field="[0].events[0].t")),
    ("t-overflow", b'[{"file": "a.csv", "group": "g", "events": [{"label": "s", '
     b'"t": 1e999}]}]', LABELS_FILE, dict(field="[0].events[0].t")),
    ("index-out-of-range", [entry(), entry(events=[ev(index=3), ev("slip", index=N_A)],
                                           file="b.csv", sample_rate_hz=100)],
     LABELS_FILE, dict(field="[1].events[1].index")),
    ("index-negative", [entry(events=[ev(index=-1)])], LABELS_FILE,
     dict(field="[0].events[0].index")),
    ("t-after-end", [entry(events=[ev(t=(N_A - 0.5) / 100 + 1e-9)])], LABELS_FILE,
     dict(field="[0].events[0].t")),
    ("t-before-start", [entry(events=[ev(t=-0.006)])], LABELS_FILE,
     dict(field="[0].events[0].t")),
    ("event-duplicate", [entry(events=[ev(index=3), ev(t=0.03)])], LABELS_FILE,
     dict(field="[0].events[1]")),
    ("unknown-file", [entry(), entry("nope.csv")], LABELS_FILE, dict(field="[1].file")),
    ("file-in-subdir", [entry("sub/a.csv")], LABELS_FILE, dict(field="[0].file")),
    ("file-parent", [entry("../a.csv")], LABELS_FILE, dict(field="[0].file")),
    ("file-dotdot", [entry("..")], LABELS_FILE, dict(field="[0].file")),
    ("file-absolute", [entry("/etc/passwd")], LABELS_FILE, dict(field="[0].file")),
    ("file-backslash", [entry("..\\a.csv")], LABELS_FILE, dict(field="[0].file")),
    ("file-symlink-outside", [entry("link.csv")], LABELS_FILE, dict(field="[0].file")),
    ("file-is-directory", [entry("dir.csv")], LABELS_FILE, dict(field="[0].file")),
    ("file-listed-twice", [entry(), entry()], LABELS_FILE, dict(field="[1].file")),
    ("file-unknown-suffix", [entry(LABELS_FILE)], LABELS_FILE, dict(field="[0].file")),
    ("no-rate-for-csv-without-time", [entry("b.csv")], LABELS_FILE,
     dict(field="[0].sample_rate_hz")),
    ("no-rate-for-npz-without-t", [entry("c.npz")], LABELS_FILE,
     dict(field="[0].sample_rate_hz")),
    ("rate-disagrees-with-time", [entry(sample_rate_hz=250)], LABELS_FILE,
     dict(field="[0].sample_rate_hz")),
    ("channels-differ", [entry(), entry("other.csv")], "other.csv", {}),
    ("rates-differ", [entry(), entry("fast.csv")], LABELS_FILE, dict(field="[1].resample")),
    ("bad-cell-in-listed-csv", [entry(), entry("bad.csv")], "bad.csv",
     dict(row=2, column="fy")),
]


@pytest.mark.parametrize(("labels", "file", "where"), [c[1:] for c in LABEL_CASES],
                         ids=[c[0] for c in LABEL_CASES])
def test_malformed_labels_are_located(tmp_path, labels, file, where):
    folder = make_folder(tmp_path / "set")
    (tmp_path / "secret.csv").write_bytes(uniform_csv(N_A, rate=100.0))
    (folder / "link.csv").symlink_to(tmp_path / "secret.csv")
    raw = labels if isinstance(labels, bytes) else json.dumps(labels).encode()
    (folder / LABELS_FILE).write_bytes(raw)
    with pytest.raises(RecordingError) as info:
        load_folder(folder)
    assert_located(info.value, file, **where)


def test_missing_labels_and_missing_folder(tmp_path):
    with pytest.raises(RecordingError) as info:
        load_folder(tmp_path)
    assert_located(info.value, LABELS_FILE)
    with pytest.raises(RecordingError):
        load_folder(tmp_path / "nowhere")


def test_load_recording_fields_are_relative_to_the_entry():
    content = uniform_csv(N_A, rate=100.0)
    cases = [
        (dict(group="", events=[]), "group"),
        (dict(group="g", events=[ev(index=N_A)]), "events[0].index"),
        (dict(group="g", events=[ev(t=9.0)]), "events[0].t"),
        (dict(group="g", events=[], sample_rate_hz=10), "sample_rate_hz"),
        (dict(group="g", events="snap"), "events"),
    ]
    for kwargs, field in cases:
        with pytest.raises(RecordingError) as info:
            load_recording(content, file="up.csv", **kwargs)
        assert_located(info.value, "up.csv", field=field)


# --------------------------------------------------------------------------- happy paths


def test_csv_with_t_column():
    table = read_csv(b"t,fx,fy\n0,1,2\n0.004,3,4\n0.008,5,6\n", file="r.csv")
    assert isinstance(table, Table)
    assert table.channels == ("fx", "fy")
    assert table.sample_rate_hz == 250.0
    assert table.t0 == 0.0
    assert table.data.dtype == np.float64 and table.data.shape == (3, 2)
    assert np.array_equal(table.data, [[1, 2], [3, 4], [5, 6]])
    assert not table.data.flags.writeable


def test_csv_with_timestamp_ms_column_anywhere():
    table = read_csv(b"fx,timestamp,fy\n1,1000,2\n3,1002,4\n5,1004,6\n", file="r.csv")
    assert table.channels == ("fx", "fy")
    assert table.sample_rate_hz == 500.0
    assert table.t0 == 1.0
    assert np.array_equal(table.data, [[1, 2], [3, 4], [5, 6]])


def test_csv_tolerant_syntax():
    content = (b'\xef\xbb\xbf"t", fx ,fy\r\n0, 1.5 ,"2"\r\n0.01,\t-3e-2,+.5\r\n'
               b"0.02,INF_NOT,1\r\n")
    with pytest.raises(RecordingError):
        read_csv(content, file="r.csv")
    content = b'\xef\xbb\xbf"t", fx ,fy\r\n0, 1.5 ,"2"\r\n0.01,\t-3e-2,+.5\r\n\r\n\n  \n'
    table = read_csv(content, file="r.csv")
    assert table.channels == ("fx", "fy")
    assert np.array_equal(table.data, [[1.5, 2.0], [-0.03, 0.5]])
    assert table.sample_rate_hz == 100.0


def test_csv_rate_check_tolerance():
    jitter = [0.0, 0.01, 0.02 + 0.00009, 0.03, 0.04 - 0.00009, 0.05]  # periods within 1 %
    table = read_csv(csv_text("t,a", [(repr(v), 1) for v in jitter]), file="r.csv")
    assert table.sample_rate_hz == 100.0
    assert RATE_TOLERANCE == 0.01
    # a declared rate that agrees within the tolerance wins, exactly
    table = read_csv(csv_text("t,a", [(repr(v), 1) for v in jitter]), file="r.csv",
                     sample_rate_hz=100.5)
    assert table.sample_rate_hz == 100.5


def test_sources_agree(tmp_path):
    content = uniform_csv(200, rate=250.0, time="timestamp", t0=12.5)
    path = tmp_path / "r.csv"
    path.write_bytes(content)
    tables = [read_table(s, file="R.CSV") for s in (path, str(path), content,
                                                   io.BytesIO(content), bytearray(content))]
    for table in tables[1:]:
        assert np.array_equal(table.data, tables[0].data)
        assert table.channels == tables[0].channels
        assert table.sample_rate_hz == 250.0
        assert table.t0 == pytest.approx(12.5)


def test_npz_with_channels_and_t(tmp_path):
    data = np.arange(20, dtype=np.int32).reshape(10, 2)
    content = npz_bytes(data=data, channels=np.array(["fx", "tz"]), t=3.0 + np.arange(10) / 50)
    table = read_npz(content, file="r.npz")
    assert table.channels == ("fx", "tz")
    assert table.sample_rate_hz == 50.0
    assert table.t0 == 3.0
    assert table.data.dtype == np.float64
    assert np.array_equal(table.data, data)
    rec = load_recording(content, file="r.npz", group="g",
                         events=[ev(t=3.1), ev("slip", index=9)])
    assert rec.events == (Event("snap", 5), Event("slip", 9))


def test_npz_without_channels_or_t(tmp_path):
    path = tmp_path / "r.npz"
    np.savez_compressed(path, data=np.ones((7, 3), dtype=np.float32), extra=np.zeros(2))
    table = read_table(path, file="r.npz", sample_rate_hz=1000)
    assert table.channels == ("ch0", "ch1", "ch2")
    assert table.sample_rate_hz == 1000.0 and table.t0 == 0.0
    assert table.data.shape == (7, 3)
    bytes_channels = read_npz(npz_bytes(data=np.ones((2, 1)), channels=np.array([b"fz"])),
                              file="r.npz", sample_rate_hz=1)
    assert bytes_channels.channels == ("fz",)


def test_folder_with_every_kind_of_entry(tmp_path):
    folder = tmp_path / "my-set"
    folder.mkdir()
    (folder / "a.csv").write_bytes(uniform_csv(N_A, rate=100.0, t0=2.0))
    (folder / "b.csv").write_bytes(uniform_csv(N_A, rate=100.0, time=""))
    (folder / "c.csv").write_bytes(uniform_csv(N_A, rate=100.0, time="timestamp", t0=100.0))
    (folder / "d.npz").write_bytes(npz_bytes(data=np.zeros((N_A, 2)),
                                             channels=np.array(["fx", "fy"])))
    (folder / "ignored.csv").write_bytes(b"not,a\nvalid,csv\n")  # not listed: ignored
    (folder / "ignored.npz").write_bytes(b"junk")
    labels = [
        entry("a.csv", "p1", [ev(t=2.0312), ev("slip", index=40), ev(index=10),
                              ev("slip", t=2.3449), ev(t=2.0468)]),
        entry("b.csv", "p1", [ev(t=0.2)], sample_rate_hz=100),
        entry("c.csv", "p2", [ev(t=100.45)], sample_rate_hz=100.0),
        entry("d.npz", "p2", [], sample_rate_hz=100),
    ]
    (folder / LABELS_FILE).write_text(json.dumps(labels))
    ds = load_folder(folder)
    assert isinstance(ds, Dataset)
    assert ds.name == "my-set"
    assert [r.name for r in ds] == ["a.csv", "b.csv", "c.csv", "d.npz"]
    assert ds.channels == ("fx", "fy") and ds.sample_rate_hz == 100.0
    assert ds.groups == ("p1", "p2")
    a, b, c, d = ds.recordings
    # t → nearest sample on the file's time base (t0 = 2.0 s for a.csv)
    assert a.events == (Event("snap", 3), Event("snap", 5), Event("snap", 10),
                        Event("slip", 34), Event("slip", 40))
    assert a.labels == {"snap", "slip"}
    assert list(a.event_indices("snap")) == [3, 5, 10]
    assert b.events == (Event("snap", 20),)  # no time column: round(t * rate)
    assert c.events == (Event("snap", 45),)
    assert d.events == () and d.group == "p2"
    assert ds.labels == {"snap", "slip"}


def test_relative_folder_name(tmp_path, monkeypatch):
    folder = tmp_path / "named"
    folder.mkdir()
    (folder / "a.csv").write_bytes(uniform_csv(N_A))
    (folder / LABELS_FILE).write_text(json.dumps([entry()]))
    monkeypatch.chdir(folder)
    assert load_folder(".").name == "named"


def _random_recordings(seed: int) -> list[Recording]:
    rng = np.random.default_rng(seed)
    recs = []
    for k in range(4):
        n = int(rng.integers(1, 400))
        data = rng.standard_normal((n, 3)) * 10.0 ** rng.integers(-300, 300, (n, 3))
        data[0, 0] = -0.0
        if n > 2:
            data[1, 1] = 5e-324
            data[2, 2] = np.finfo(np.float64).max
        events = tuple(Event(label, int(i)) for label, i in
                       zip(["snap", "slip", "snap"], rng.integers(0, n, 3), strict=True))
        recs.append(Recording(name=f"part{k}_rec.csv", data=data,
                              channels=("Fx", "F y", 'T,"z"'), sample_rate_hz=1000 / 3,
                              group=f"part{k % 2}", events=tuple(set(events))))
    return recs


def test_write_folder_round_trips_exactly(tmp_path):
    recs = _random_recordings(7)
    write_folder(recs, tmp_path / "out")
    ds = load_folder(tmp_path / "out")
    assert ds.name == "out"
    assert len(ds) == len(recs)
    for orig, back in zip(recs, ds, strict=True):
        assert back.name == orig.name
        assert back.channels == orig.channels
        assert back.sample_rate_hz == orig.sample_rate_hz
        assert back.group == orig.group
        assert back.events == orig.events
        assert back.data.shape == orig.data.shape
        assert np.array_equal(back.data.view(np.int64), orig.data.view(np.int64))  # bitwise


def test_write_csv_refuses_unrepresentable_channel_names(tmp_path):
    for name in ("t", "timestamp", " Fx", "F\nx"):
        rec = Recording(name="r.csv", data=np.ones((2, 1)), channels=(name,),
                        sample_rate_hz=10, group="g")
        with pytest.raises(RecordingError) as info:
            write_csv(rec, tmp_path / "r.csv")
        assert info.value.column == name


def test_load_recording_from_an_upload_stream():
    content = uniform_csv(N_A, rate=100.0, time="timestamp", t0=1_700_000_000.0)
    rec = load_recording(io.BytesIO(content), file="up.csv", group="part9",
                         events=[ev(t=1_700_000_000.104), ev("slip", index=0)])
    assert rec.name == "up.csv" and rec.group == "part9"
    assert rec.sample_rate_hz == 100.0
    assert rec.events == (Event("slip", 0), Event("snap", 10))


def test_recording_error_keeps_its_location_when_pickled():
    exc = RecordingError("bad", file="a.csv", row=3, column="fx", field="[0].events")
    back = pickle.loads(pickle.dumps(exc))
    assert (back.problem, back.file, back.row, back.column, back.field) == (
        "bad", "a.csv", 3, "fx", "[0].events")
    assert str(back) == str(exc)


def test_recording_leaves_the_callers_array_writable():
    data = np.zeros((4, 2))
    rec = Recording(name="r", data=data, channels=("a", "b"), sample_rate_hz=10, group="g",
                    events=(Event("snap", np.int64(2)),))
    assert data.flags.writeable and not rec.data.flags.writeable
    assert type(rec.events[0].index) is int
    with pytest.raises(RecordingError) as info:
        Recording(name="r", data=data, channels=("a", "b"), sample_rate_hz=10, group="g",
                  events=(Event("snap", 1.5),))
    assert info.value.field == "events[0]"


# --------------------------------------------------------------------------- properties


def _read_any(content: bytes, rate) -> None:
    for reader, file in ((read_csv, "x.csv"), (read_npz, "x.npz")):
        try:
            table = reader(content, file=file, sample_rate_hz=rate)
        except RecordingError:
            continue
        assert table.data.ndim == 2 and table.data.shape[0] >= 1
        assert np.isfinite(table.data).all()
        assert table.sample_rate_hz > 0 and len(table.channels) == table.data.shape[1]


@settings(max_examples=300, deadline=None)
@given(content=st.binary(max_size=300), rate=st.sampled_from([None, 100.0]))
def test_arbitrary_bytes_raise_only_recording_errors(content, rate):
    _read_any(content, rate)


_CSV_ALPHABET = st.sampled_from([*'0123456789.,-+eEtnaifx \t\r\n"', "\xff", "é", "\x00"])


@settings(max_examples=300, deadline=None)
@given(header=st.sampled_from(["t,a,b", "timestamp,a", "a,b", "a", "t", "a,a", "a,,b", ""]),
       body=st.text(alphabet=_CSV_ALPHABET, max_size=120),
       rate=st.sampled_from([None, 100.0]))
def test_arbitrary_csv_text_raises_only_recording_errors(header, body, rate):
    content = (header + "\n" + body).encode("utf-8", errors="surrogatepass")
    _read_any(content, rate)
    _read_any(body.encode("utf-8"), rate)


_GOOD_CELL = st.one_of(
    st.floats(allow_nan=False, allow_infinity=False).map(repr),
    st.integers(-(10**20), 10**20).map(str),
    st.sampled_from([" 1.5", "2 ", '"3"', "+.5", "5.", "-0", "1E-3", "\t7"]),
)
_BAD_CELL = st.sampled_from(["", " ", "x", "1e", "1_0", "0x1", "nan", "-inf", "1e999",
                             '"1,5"', "١", "\ufeff1", "\x001", "é", "1 2", "--1"])


@st.composite
def csv_documents(draw):
    """A CSV of plausible shape, perhaps damaged once; returns (bytes, expected, has_time).

    ``expected`` is the channel data when the document is valid, None when damaged.
    """
    names = draw(st.lists(st.sampled_from(["fx", "fy", " fz ", "t", "timestamp"]),
                          min_size=1, max_size=4, unique=True))
    time_cols = [k for k, name in enumerate(names) if name in ("t", "timestamp")]
    n = draw(st.integers(0, 6))
    newline = draw(st.sampled_from(["\n", "\r\n", "\r"]))
    damage = draw(st.sampled_from(["none"] * 6 + ["cell", "drop", "add", "blank", "time"]))
    where = draw(st.integers(0, max(n - 1, 0)))
    damaged = False
    grid, expected = [], []
    for i in range(n):
        cells, values = [], []
        for name in names:
            if name == "t":
                cell = repr(i * 0.01)
            elif name == "timestamp":
                cell = repr(1e3 + i * 10.0)
            else:
                cell = draw(_GOOD_CELL)
                values.append(float(cell.strip(' \t"')))
            cells.append(cell)
        grid.append(cells)
        expected.append(values)
    if n and damage == "cell":
        grid[where][draw(st.integers(0, len(names) - 1))] = draw(_BAD_CELL)
        damaged = True
    elif n and damage == "add":
        grid[where].append("1")
        damaged = True
    elif n and damage in ("drop", "blank"):
        grid[where] = grid[where][:-1] if damage == "drop" else []
        damaged = True
    elif damage == "time" and time_cols and n >= 2:
        grid[where][time_cols[0]] = grid[where - 1 if where else 1][time_cols[0]]
        damaged = True
    rows = [",".join(cells) for cells in grid]
    if rows and not rows[-1].strip(" \t"):  # a trailing blank line is ignored, not damage
        rows.pop()
        expected.pop()
        n -= 1
        damaged = damaged and where < n
    text = newline.join([",".join(names), *rows]) + draw(st.sampled_from(["", newline, "\n\n"]))
    valid = (not damaged and n >= (2 if time_cols else 1) and len(time_cols) <= 1
             and len(names) > len(time_cols))
    return text.encode("utf-8"), (np.array(expected) if valid else None), bool(time_cols)


@settings(max_examples=400, deadline=None)
@given(doc=csv_documents())
def test_plausible_csv_reads_exactly_or_fails_cleanly(doc):
    """The reader accepts exactly the valid documents, with the exact values."""
    content, expected, has_time = doc
    try:
        table = read_csv(content, file="x.csv", sample_rate_hz=None if has_time else 100.0)
    except RecordingError as exc:
        assert expected is None, f"valid CSV refused: {exc}"
        assert exc.file == "x.csv"
        return
    assert expected is not None, "damaged CSV accepted"
    assert np.array_equal(table.data, expected.reshape(table.data.shape))
    assert table.sample_rate_hz == 100.0


_json_scalar = st.one_of(
    st.none(), st.booleans(), st.integers(-3, N_A + 3), st.integers(),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from(["a.csv", "b.csv", "c.npz", "../a.csv", "sub/a.csv", "..", "", "g",
                     "snap", "dir.csv", LABELS_FILE, "nope.csv"]),
)
_json_keys = st.sampled_from(["file", "group", "events", "sample_rate_hz", "label", "index",
                              "t", "x"])
_json = st.recursive(
    _json_scalar,
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(_json_keys, inner, max_size=5),
    max_leaves=20,
)
_event = st.one_of(
    st.fixed_dictionaries({"label": st.sampled_from(["snap", "slip"]),
                           "index": st.integers(-2, N_A + 1)}),
    st.fixed_dictionaries({"label": st.sampled_from(["snap", "slip"]),
                           "t": st.floats(-0.1, 0.6)}),
    st.fixed_dictionaries({"label": _json_scalar},
                          optional={"index": _json_scalar, "t": _json_scalar, "x": _json}),
)
_entry = st.fixed_dictionaries(
    {"file": st.sampled_from(["a.csv", "a.csv", "b.csv", "c.npz", "bad.csv", "other.csv"]),
     "group": st.sampled_from(["g1", "g2", "g1"])},
    optional={"events": st.lists(_event, max_size=4) | _json,
              "sample_rate_hz": st.sampled_from([None, 100, 100.0, 250, -1, "100"]) | _json},
)

_clean_entry = st.one_of(
    st.fixed_dictionaries({"file": st.just("a.csv"), "group": st.just("g1"),
                           "events": st.lists(_event, max_size=3)}),
    st.fixed_dictionaries({"file": st.sampled_from(["b.csv", "c.npz"]),
                           "group": st.just("g2"), "sample_rate_hz": st.just(100),
                           "events": st.lists(_event, max_size=3)}),
)


def test_arbitrary_labels_raise_only_recording_errors(tmp_path):
    folder = make_folder(tmp_path / "set")
    outcomes = {"ok": 0, "error": 0}

    @settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
    @given(labels=st.one_of(_json, st.lists(_entry | _json, max_size=4),
                            st.lists(_entry, min_size=1, max_size=3),
                            st.lists(_clean_entry, min_size=1, max_size=3)))
    def check(labels):
        (folder / LABELS_FILE).write_text(json.dumps(labels))
        try:
            ds = load_folder(folder)
        except RecordingError as exc:
            outcomes["error"] += 1
            assert exc.file in (LABELS_FILE, "a.csv", "b.csv", "c.npz", "bad.csv", "other.csv")
            return
        outcomes["ok"] += 1
        assert len(ds) == len(labels)
        assert all(0 <= e.index < r.n_samples for r in ds for e in r.events)

    check()
    assert outcomes["ok"] > 0 and outcomes["error"] > 0
    assert sorted(os.listdir(folder)) == sorted(  # nothing written but labels.json
        ["a.csv", "b.csv", "c.npz", "other.csv", "fast.csv", "bad.csv", "dir.csv", LABELS_FILE])


@settings(max_examples=150, deadline=None)
@given(text=st.text(alphabet=st.sampled_from(list('[]{}",:0123456789.-eNaI abcfilstv')),
                    max_size=80))
def test_arbitrary_labels_text_raises_only_recording_errors(text, tmp_path_factory):
    folder = tmp_path_factory.getbasetemp() / "labels-text"
    if not (folder / "a.csv").exists():
        make_folder(folder)
    (folder / LABELS_FILE).write_text(text)
    try:
        load_folder(folder)
    except RecordingError:
        pass
