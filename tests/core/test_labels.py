"""The labels parser and the reading options (core.recordings.labels, .options): the edges
of the half-sample rule, the file's own clock, attributes, delimiters, time columns,
channel maps and resampling."""

from __future__ import annotations

import io

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from core.recordings import Event, RecordingError, load_recording, read_csv
from core.recordings.labels import attributes_of, parse_events, resolve_events
from core.recordings.options import ReadOptions, read_options
from core.recordings.readers import TimeSpec, detect_delimiter


def resolve(events, n=100, rate=100.0, t0=0.0):
    return resolve_events(parse_events(events, "f.csv"), n, rate, "f.csv", t0=t0)


def test_index_and_t_agree_to_within_half_a_sample():
    assert resolve([{"label": "s", "index": 10, "t": 0.105}]) == (Event("s", 10),)
    assert resolve([{"label": "s", "index": 10, "t": 0.095}]) == (Event("s", 10),)
    with pytest.raises(RecordingError) as info:
        resolve([{"label": "s", "index": 10, "t": 0.1051}])
    assert info.value.field == "events[0]"
    assert "10" in info.value.problem and "0.1051" in info.value.problem


def test_t_counts_from_the_first_sample_or_else_on_the_files_clock():
    assert resolve([{"label": "s", "t": 0.2}], t0=1_700_000_000.0) == (Event("s", 20),)
    assert resolve([{"label": "s", "t": 1_700_000_000.3}], t0=1_700_000_000.0) == (
        Event("s", 30),)
    with pytest.raises(RecordingError) as info:
        resolve([{"label": "s", "t": 5.0}], t0=2.0)
    assert info.value.field == "events[0].t" and "file's clock" in info.value.problem


def test_attributes_keep_scalars_merge_an_explicit_object_and_name_bad_keys():
    entry = {"file": "a.csv", "op": "anna", "attributes": {"take": 2}, "ok": None}
    assert attributes_of(entry, {"file", "resample"}, file="labels.json") == {
        "take": 2, "op": "anna", "ok": None}
    with pytest.raises(RecordingError) as typo:
        attributes_of({"resampel": True}, {"file", "resample"}, file="labels.json")
    assert "did you mean 'resample'" in typo.value.problem
    for bad, field in (({"file": "a", "x": [1]}, "[3].x"),
                       ({"file": "a", "x": float("nan")}, "[3].x"),
                       ({"file": "a", "x": 1 << 70}, "[3].x"),
                       ({"file": "a", "attributes": [1]}, "[3].attributes"),
                       ({"file": "a", "x": 1, "attributes": {"x": 2}}, "[3].x"),
                       ({"file": "a", "resampel": True}, "[3].resampel")):
        with pytest.raises(RecordingError) as info:
            attributes_of(bad, {"file", "resample"}, file="labels.json", where="[3].")
        assert info.value.field == field, bad


def test_the_delimiter_is_what_the_header_holds_most_of():
    assert detect_delimiter(b"t;Fx;Fy") == ";"
    assert detect_delimiter(b"t\tFx\tFy") == "\t"
    assert detect_delimiter(b't,"a;b",Fy') == ","
    assert detect_delimiter(b"Fx") == ","
    table = read_csv(b"t;Fx;Fy\n0;1;2\n0.01;3;4\n", file="s.csv")
    assert table.channels == ("Fx", "Fy") and table.sample_rate_hz == 100.0
    with pytest.raises(RecordingError) as info:
        read_csv(b"t;Fx;Fy\n0;1;2\n0.01;3\n", file="s.csv")
    assert info.value.row == 2 and "separated by ';'" in info.value.problem


def test_a_named_time_column_in_each_unit_also_in_parquet():
    for unit, scale in (("s", 1), ("ms", 1e3), ("us", 1e6), ("ns", 1e9)):
        body = "clock,Fx\n" + "".join(f"{k * 0.004 * scale!r},{k}\n" for k in range(5))
        table = read_csv(body.encode(), file="c.csv", time=TimeSpec("clock", unit))
        assert table.sample_rate_hz == 250.0 and table.channels == ("Fx",), unit
    buffer = io.BytesIO()
    pq.write_table(pa.table({"time_ms": [0.0, 4.0, 8.0], "Fx": [1.0, 2.0, 3.0]}), buffer)
    table = load_recording(buffer.getvalue(), file="p.parquet", group="g", events=[],
                           options=ReadOptions(time_column="time_ms", time_unit="ms"))
    assert table.sample_rate_hz == 250.0 and table.channels == ("Fx",)
    with pytest.raises(RecordingError) as info:
        load_recording(b"data", file="r.npz", group="g", events=[],
                       options=ReadOptions(time_column="t"))
    assert info.value.field == "time_column"


def test_options_are_checked_and_name_their_field():
    for values, field in (({"time_unit": "min"}, "time_unit"),
                          ({"time_column": 3}, "time_column"),
                          ({"resample": "yes"}, "resample"),
                          ({"channel_map": ["Fx"]}, "channel_map"),
                          ({"channel_map": {"a": "X", "b": "X"}}, "channel_map"),
                          ({"channel_map": {"a": 1}}, "channel_map.a")):
        with pytest.raises(RecordingError) as info:
            read_options(values, file="labels.json", where="[0].")
        assert info.value.field == f"[0].{field}", values


def test_resampling_maps_events_and_refuses_ratios_that_are_not_simple():
    body = "t,Fx\n" + "".join(f"{k / 300!r},{float(np.sin(k / 10))!r}\n" for k in range(90))
    rec = load_recording(body.encode(), file="r.csv", group="g",
                         events=[{"label": "s", "index": 30}],
                         options=ReadOptions(resample=True), target_rate_hz=250.0)
    assert rec.sample_rate_hz == 250.0 and rec.n_samples == 75
    assert rec.events == (Event("s", 25),)
    within = load_recording(body.encode(), file="r.csv", group="g", events=[],
                            target_rate_hz=301.0)  # within 1 %: the dataset's rate, as is
    assert within.sample_rate_hz == 301.0 and within.n_samples == 90
    with pytest.raises(RecordingError) as info:
        load_recording(body.encode(), file="r.csv", group="g", events=[],
                       options=ReadOptions(resample=True), target_rate_hz=251.3771)
    assert info.value.field == "resample" and "simple fraction" in info.value.problem
