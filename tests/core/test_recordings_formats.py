"""Parquet and ROS 2 bag uploads (SPEC §2): real files written in tmp_path, read back."""

from __future__ import annotations

import io
import math
import os
import tempfile
import zipfile
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from core.recordings import (
    JITTER_TOLERANCE,
    MAX_GAP_PERIODS,
    RecordingError,
    load_folder,
    load_recording,
    read_parquet,
    read_rosbag,
    read_table,
)

# --------------------------------------------------------------------------- helpers


def assert_located(err: RecordingError, file: str, **where) -> None:
    assert err.file == file, str(err)
    for key in ("row", "column", "field"):
        assert getattr(err, key) == where.get(key), f"{key}: {err}"


def parquet_bytes(table: pa.Table) -> bytes:
    sink = io.BytesIO()
    pq.write_table(table, sink)
    return sink.getvalue()


RNG = np.random.default_rng(20240611)

# --------------------------------------------------------------------------- Parquet


def test_parquet_with_t_seconds(tmp_path):
    n = 400
    t = 2.5 + np.arange(n) / 250.0
    fx = RNG.normal(size=n)
    fy = RNG.integers(-1000, 1000, size=n).astype(np.int32)
    path = tmp_path / "rec.parquet"
    pq.write_table(pa.table({"Fx": fx, " t ": t, "Fy": fy}), path)
    for source in (path, str(path), path.read_bytes(), io.BytesIO(path.read_bytes())):
        table = read_parquet(source, file="rec.parquet")
        assert table.channels == ("Fx", "Fy")
        assert table.sample_rate_hz == 250.0
        assert table.t0 == pytest.approx(2.5, abs=1e-12)
        assert table.data.dtype == np.float64 and not table.data.flags.writeable
        np.testing.assert_array_equal(table.data, np.column_stack([fx, fy]))


def test_parquet_with_timestamp_ms_and_chunks(tmp_path):
    n = 300
    ms = 1000 + 10 * np.arange(n, dtype=np.int64)  # 100 Hz in milliseconds
    values = RNG.normal(size=(n, 3)).astype(np.float32)
    table = pa.table({"timestamp": ms, "a": values[:, 0], "b": values[:, 1],
                      "c": values[:, 2]})
    path = tmp_path / "rec.parquet"
    pq.write_table(table, path, row_group_size=64)  # several row groups → several chunks
    out = read_table(path, file="rec.parquet", sample_rate_hz=100)
    assert out.channels == ("a", "b", "c")
    assert out.sample_rate_hz == 100.0
    assert out.t0 == pytest.approx(1.0)
    np.testing.assert_array_equal(out.data, values.astype(np.float64))


def test_parquet_without_time_needs_a_rate():
    data = {"x": np.arange(5, dtype=np.uint16), "y": np.linspace(0, 1, 5, dtype=np.float16)}
    content = parquet_bytes(pa.table(data))
    table = read_parquet(content, file="r.parquet", sample_rate_hz=1000)
    assert table.channels == ("x", "y") and table.sample_rate_hz == 1000.0 and table.t0 == 0.0
    np.testing.assert_array_equal(table.data[:, 0], np.arange(5))
    np.testing.assert_array_equal(table.data[:, 1], data["y"].astype(np.float64))
    with pytest.raises(RecordingError) as info:
        read_parquet(content, file="r.parquet")
    assert_located(info.value, "r.parquet", field="sample_rate_hz")


def test_parquet_numeric_dictionary_encoding_is_transparent():
    # Parquet's dictionary encoding of numbers reads back as plain numbers: accepted.
    content = parquet_bytes(pa.table({"d": pa.array([1.5, 2.5, 1.5]).dictionary_encode()}))
    table = read_parquet(content, file="r.parquet", sample_rate_hz=10)
    assert table.data[:, 0].tolist() == [1.5, 2.5, 1.5]


def _good_parquet() -> bytes:
    return parquet_bytes(pa.table({"t": np.arange(20) / 100.0, "Fx": np.ones(20)}))


PARQUET_CASES = [
    ("string", pa.table({"t": [0.0, 0.01], "Fx": [1.0, 2.0], "label": ["a", "b"]}), None,
     {"column": "label"}),
    ("boolean", pa.table({"Fx": [1.0, 2.0], "on": [True, False]}), 10, {"column": "on"}),
    ("nested", pa.table({"Fx": [1.0, 2.0], "v": [[1.0], [2.0]]}), 10, {"column": "v"}),
    ("struct", pa.table({"s": [{"a": 1}, {"a": 2}], "Fx": [1.0, 2.0]}), 10, {"column": "s"}),
    ("dictionary", pa.table({"Fx": [1.0, 2.0],
                             "d": pa.array(["a", "b"]).dictionary_encode()}), 10,
     {"column": "d"}),
    ("decimal", pa.table({"Fx": pa.array([1, 2], pa.decimal128(5, 2))}), 10,
     {"column": "Fx"}),
    ("time typed", pa.table({"t": pa.array([0, 1], pa.timestamp("ms")), "Fx": [1.0, 2.0]}),
     None, {"column": "t"}),
    # nulls: the first in file order (row, then column) wins
    ("null", pa.table({"Fx": [1.0, 2.0, None, 4.0], "Fy": [1, None, 3, 4]}), 10,
     {"row": 2, "column": "Fy"}),
    ("null same row", pa.table({"Fx": [1.0, None], "Fy": [1.0, None]}), 10,
     {"row": 2, "column": "Fx"}),
    ("null time", pa.table({"t": [0.0, None, 0.2], "Fx": [1.0, 2.0, 3.0]}), None,
     {"row": 2, "column": "t"}),
    ("all-null column", pa.table({"Fx": [1.0, 2.0], "n": pa.nulls(2)}), 10, {"column": "n"}),
    ("nan", pa.table({"Fx": [1.0, 2.0, 3.0], "Fy": [1.0, 2.0, math.nan]}), 10,
     {"row": 3, "column": "Fy"}),
    ("inf time", pa.table({"t": [0.0, math.inf], "Fx": [1.0, 2.0]}), None,
     {"row": 2, "column": "t"}),
    ("non-uniform", pa.table({"t": [0.0, 0.01, 0.02, 0.05], "Fx": [1.0] * 4}), None,
     {"row": 4, "column": "t"}),
    ("decreasing", pa.table({"t": [0.0, 0.01, 0.005], "Fx": [1.0] * 3}), None,
     {"row": 3, "column": "t"}),
    ("both time columns", pa.table({"t": [0.0], "timestamp": [0.0], "Fx": [1.0]}), 10,
     {"column": "timestamp"}),
    ("only time", pa.table({"t": [0.0, 0.1]}), None, {}),
    ("no columns", pa.table({}), 10, {}),
    ("duplicate name", pa.table([[1.0], [2.0]], names=["Fx", " Fx"]), 10, {"column": "Fx"}),
    ("blank name", pa.table([[1.0], [2.0]], names=["Fx", " "]), 10, {"column": "#2"}),
    ("zero rows", pa.table({"Fx": pa.array([], pa.float64())}), 10, {}),
    ("rate disagrees", pa.table({"t": np.arange(5) / 100.0, "Fx": np.ones(5)}), 250,
     {"field": "sample_rate_hz"}),
    ("bad rate", pa.table({"Fx": [1.0]}), -1, {"field": "sample_rate_hz"}),
    ("not parquet", os.urandom(2000), 10, {}),
    ("csv", b"t,Fx\n0,1\n0.01,2\n", None, {}),
    ("truncated", _good_parquet()[:-40], None, {}),
    ("truncated body", _good_parquet()[:60] + _good_parquet()[-200:], None, {}),
    ("empty", b"", 10, {}),
]


@pytest.mark.parametrize(("content", "rate", "where"), [c[1:] for c in PARQUET_CASES],
                         ids=[c[0] for c in PARQUET_CASES])
def test_malformed_parquet_is_located(tmp_path, content, rate, where):
    if isinstance(content, pa.Table):
        content = parquet_bytes(content)
    path = tmp_path / "bad.parquet"
    path.write_bytes(content)
    for source in (path, content, io.BytesIO(content)):
        with pytest.raises(RecordingError) as info:
            read_parquet(source, file="bad.parquet", sample_rate_hz=rate)
        assert_located(info.value, "bad.parquet", **where)


def test_parquet_in_a_folder_and_load_recording(tmp_path):
    n = 100
    t = np.arange(n) / 200.0
    pq.write_table(pa.table({"t": t, "Fz": np.sin(t)}), tmp_path / "r1.parquet")
    (tmp_path / "labels.json").write_text(
        '[{"file": "r1.parquet", "group": "g", "events": [{"label": "snap", "t": 0.1}]}]'
    )
    dataset = load_folder(tmp_path)
    (rec,) = dataset.recordings
    assert rec.channels == ("Fz",) and rec.sample_rate_hz == 200.0
    assert rec.event_indices("snap").tolist() == [20]
    with pytest.raises(RecordingError) as info:
        load_recording(tmp_path / "r1.parquet", file="r1.parquet", group="g", events=[],
                       topic="/wrench")
    assert_located(info.value, "r1.parquet", field="topic")


# --------------------------------------------------------------------------- ROS 2 bags

WRENCH = "geometry_msgs/msg/WrenchStamped"
JOINTS = "sensor_msgs/msg/JointState"
JOINT_NAMES = tuple(f"panda_joint{k}" for k in range(1, 8))
SEC0 = 1_700_000_000
NS = 1_000_000_000


def _stamp_ns(k_ns: np.ndarray) -> np.ndarray:
    return SEC0 * NS + np.asarray(k_ns, dtype=np.int64)


def _expected_topics():
    """Per topic: (type, stamps in ns, values N×C, header stamps written?)."""
    n = 500
    uniform = _stamp_ns(np.arange(n) * 4_000_000)  # 250 Hz
    jitter = _stamp_ns(np.cumsum(np.r_[0, 4_000_000 + RNG.integers(-600_000, 600_000,
                                                                     size=n - 1)]))
    gap_periods = np.full(n - 1, 4_000_000)
    gap_periods[55] = 12_000_000  # the period ending at message 57 (1-based)
    gap = _stamp_ns(np.r_[0, np.cumsum(gap_periods)])
    return {
        "/wrench": (WRENCH, uniform, RNG.normal(size=(n, 6)), True),
        "/joints": (JOINTS, _stamp_ns(np.arange(300) * 10_000_000), RNG.normal(size=(300, 7)),
                    True),
        "/wrench_jitter": (WRENCH, jitter, RNG.normal(size=(n, 6)), True),
        "/wrench_gap": (WRENCH, gap, RNG.normal(size=(n, 6)), True),
        "/wrench_unstamped": (WRENCH, uniform[:50], RNG.normal(size=(50, 6)), False),
    }


TOPICS = _expected_topics()


def _header(ts, ns: int):
    t = ts.types["builtin_interfaces/msg/Time"](sec=int(ns // NS), nanosec=int(ns % NS))
    return ts.types["std_msgs/msg/Header"](stamp=t, frame_id="sensor")


def _wrench(ts, ns: int, v) -> object:
    vec = ts.types["geometry_msgs/msg/Vector3"]
    wrench = ts.types["geometry_msgs/msg/Wrench"](force=vec(x=v[0], y=v[1], z=v[2]),
                                                 torque=vec(x=v[3], y=v[4], z=v[5]))
    return ts.types[WRENCH](header=_header(ts, ns), wrench=wrench)


def _joints(ts, ns: int, names, effort) -> object:
    k = len(names)
    return ts.types[JOINTS](header=_header(ts, ns), name=list(names),
                            position=np.zeros(k), velocity=np.zeros(k),
                            effort=np.asarray(effort, dtype=np.float64))


def _write_bag(path: Path, plugin: StoragePlugin) -> Path:
    ts = get_typestore(Stores.ROS2_HUMBLE)
    with Writer(path, version=9, storage_plugin=plugin) as writer:
        for topic, (msgtype, stamps, values, stamped) in TOPICS.items():
            conn = writer.add_connection(topic, msgtype, typestore=ts)
            for k, ns in enumerate(stamps):
                header_ns = int(ns) if stamped else 0
                if msgtype == WRENCH:
                    msg = _wrench(ts, header_ns, values[k])
                else:
                    msg = _joints(ts, header_ns, JOINT_NAMES, values[k])
                # received 1 ms after the stamp
                writer.write(conn, int(ns) + 1_000_000, ts.serialize_cdr(msg, msgtype))
        chatter = writer.add_connection("/chatter", "std_msgs/msg/String", typestore=ts)
        writer.write(chatter, SEC0 * NS, ts.serialize_cdr(
            ts.types["std_msgs/msg/String"](data="hi"), "std_msgs/msg/String"))
        writer.add_connection("/empty", WRENCH, typestore=ts)
        no_effort = writer.add_connection("/joints_no_effort", JOINTS, typestore=ts)
        renamed = writer.add_connection("/joints_renamed", JOINTS, typestore=ts)
        for k in range(5):
            ns = SEC0 * NS + k * 10_000_000
            writer.write(no_effort, ns, ts.serialize_cdr(
                _joints(ts, ns, JOINT_NAMES, []), JOINTS))
            names = JOINT_NAMES if k < 2 else (*JOINT_NAMES[:6], "gripper")
            writer.write(renamed, ns, ts.serialize_cdr(
                _joints(ts, ns, names, np.ones(7)), JOINTS))
    return path


def _zip_dir(directory: Path, target: Path, *, top: str | None = "bag", extra=()) -> Path:
    with zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as archive:
        if top:
            archive.writestr(f"{top}/", "")
        for member in sorted(directory.iterdir()):
            archive.write(member, f"{top}/{member.name}" if top else member.name)
        for name, content in extra:
            archive.writestr(name, content)
    return target


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    """Upload name → upload path, for every upload form of the same bag."""
    root = tmp_path_factory.mktemp("bags")
    uploads = {}
    for plugin, ext in ((StoragePlugin.MCAP, ".mcap"), (StoragePlugin.SQLITE3, ".db3")):
        directory = _write_bag(root / f"rec_{ext[1:]}", plugin)
        (storage,) = directory.glob(f"*{ext}")
        uploads[f"rec{ext}"] = storage
        uploads[f"rec_{ext[1:]}.zip"] = _zip_dir(directory, root / f"rec_{ext[1:]}.zip")
    uploads["flat.zip"] = _zip_dir(root / "rec_mcap", root / "flat.zip", top=None)
    return uploads


FORMS = ["rec.mcap", "rec.db3", "rec_mcap.zip", "rec_db3.zip"]


def _source(path: Path, kind: str):
    if kind == "path":
        return path
    content = path.read_bytes()
    return content if kind == "bytes" else io.BytesIO(content)


@pytest.mark.parametrize("form", FORMS)
def test_bag_wrench_and_joint_state(bags, form):
    kinds = ["path", "bytes", "stream"] if form == "rec.mcap" else ["bytes"]
    for kind in kinds:
        table = read_rosbag(_source(bags[form], kind), file=form, topic="/wrench")
        _, stamps, values, _ = TOPICS["/wrench"]
        assert table.channels == ("Fx", "Fy", "Fz", "Tx", "Ty", "Tz")
        assert table.sample_rate_hz == 250.0
        assert table.t0 == pytest.approx(stamps[0] / NS, abs=1e-6)
        np.testing.assert_allclose(table.data, values, rtol=0, atol=1e-12)

    table = read_table(bags[form], file=form, topic="/joints")
    _, stamps, values, _ = TOPICS["/joints"]
    assert table.channels == JOINT_NAMES
    assert table.sample_rate_hz == 100.0
    np.testing.assert_allclose(table.data, values, rtol=0, atol=1e-12)


@pytest.mark.parametrize("form", ["rec.mcap", "rec_db3.zip"])
def test_bag_jitter_is_resampled(bags, form):
    _, stamps, values, _ = TOPICS["/wrench_jitter"]
    t = (stamps - stamps[0]) / NS
    periods = np.diff(t)
    assert np.abs(periods / np.median(periods) - 1).max() > 0.01  # really jittery
    rate = float(f"{1 / np.median(periods):.12g}")
    grid = np.arange(math.floor(t[-1] * rate + 1e-9) + 1) / rate
    expected = np.column_stack([np.interp(grid, t, values[:, j]) for j in range(6)])

    table = read_rosbag(bags[form], file=form, topic="/wrench_jitter")
    assert table.sample_rate_hz == rate
    assert table.t0 == pytest.approx(stamps[0] / NS, abs=1e-6)
    assert table.data.shape == expected.shape
    np.testing.assert_allclose(table.data, expected, rtol=0, atol=1e-12)

    # a declared rate within 1 % of the median rate wins and sets the grid
    table = read_rosbag(bags[form], file=form, topic="/wrench_jitter", sample_rate_hz=250)
    assert table.sample_rate_hz == 250.0
    grid = np.arange(math.floor(t[-1] * 250 + 1e-9) + 1) / 250.0
    expected = np.column_stack([np.interp(grid, t, values[:, j]) for j in range(6)])
    np.testing.assert_allclose(table.data, expected, rtol=0, atol=1e-12)


def test_bag_gap_is_refused_at_its_message(bags):
    for form in ("rec.db3", "rec_mcap.zip"):
        with pytest.raises(RecordingError) as info:
            read_rosbag(bags[form], file=form, topic="/wrench_gap")
        assert_located(info.value, form, row=57)
        assert "period 12.0 ms vs median 4.0 ms at message 57" in str(info.value)
        assert f"{JITTER_TOLERANCE:.0%}" in str(info.value)
        assert f"{MAX_GAP_PERIODS:g} periods" in str(info.value)


def test_bag_without_stamps_uses_receive_times(bags):
    table = read_rosbag(bags["rec.mcap"], file="rec.mcap", topic="/wrench_unstamped")
    _, stamps, values, _ = TOPICS["/wrench_unstamped"]
    assert table.sample_rate_hz == 250.0
    assert table.t0 == pytest.approx((stamps[0] + 1_000_000) / NS, abs=1e-6)
    np.testing.assert_allclose(table.data, values, rtol=0, atol=1e-12)


def test_flat_zip_and_load_recording(bags, tmp_path):
    table = read_rosbag(bags["flat.zip"], file="flat.zip", topic="/joints")
    assert table.channels == JOINT_NAMES
    _, stamps, _, _ = TOPICS["/joints"]
    t_event = stamps[42] / NS
    rec = load_recording(bags["rec_db3.zip"], file="rec_db3.zip", group="arm",
                         events=[{"label": "snap", "t": t_event}], topic="/joints")
    assert rec.channels == JOINT_NAMES and rec.event_indices("snap").tolist() == [42]


def test_bag_directory_on_the_server_side(bags, tmp_path):
    with zipfile.ZipFile(bags["rec_db3.zip"]) as archive:
        archive.extractall(tmp_path)
    table = read_rosbag(tmp_path / "bag", file="rec", topic="/wrench")
    np.testing.assert_allclose(table.data, TOPICS["/wrench"][2], rtol=0, atol=1e-12)


def test_bag_in_a_zip_of_a_bag_storage_file_only(bags, tmp_path):
    target = tmp_path / "only.zip"
    with zipfile.ZipFile(target, "w") as archive:
        archive.write(bags["rec.db3"], "some/dir/recording.db3")
    table = read_rosbag(target, file="only.zip", topic="/wrench")
    np.testing.assert_allclose(table.data, TOPICS["/wrench"][2], rtol=0, atol=1e-12)


def test_bag_with_its_own_definitions(tmp_path):
    # A JointState definition that differs from Humble's (no position, velocity): only the
    # definition carried in the bag reads it right.
    ts = get_typestore(Stores.EMPTY)
    ts.register(get_types_from_msg("builtin_interfaces/Time stamp\nstring frame_id",
                                   "std_msgs/msg/Header"))
    ts.register(get_types_from_msg("std_msgs/Header header\nstring[] name\nfloat64[] effort",
                                   JOINTS))
    efforts = RNG.normal(size=(20, 2))
    directory = tmp_path / "custom"
    with Writer(directory, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection("/j", JOINTS, typestore=ts)
        for k in range(20):
            ns = SEC0 * NS + k * 2_000_000
            msg = ts.types[JOINTS](header=_header(ts, ns), name=["a", "b"], effort=efforts[k])
            writer.write(conn, ns, ts.serialize_cdr(msg, JOINTS))
    (storage,) = directory.glob("*.mcap")
    table = read_rosbag(storage.read_bytes(), file="custom.mcap", topic="/j")
    assert table.channels == ("a", "b") and table.sample_rate_hz == 500.0
    np.testing.assert_allclose(table.data, efforts, rtol=0, atol=1e-12)


def test_zip_member_names_are_not_trusted(bags, tmp_path, monkeypatch):
    private = tmp_path / "private-tmp"
    private.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(private))
    upload_dir = tmp_path / "uploads"
    upload_dir.mkdir()
    source = tmp_path / "rec_mcap"
    with zipfile.ZipFile(bags["rec_mcap.zip"]) as archive:
        archive.extractall(source)
    evil = _zip_dir(source / "bag", upload_dir / "evil.zip", extra=[
        ("bag/../../escaped.txt", b"x"), ("/abs.txt", b"x"), ("bag/.hidden", b"x"),
        ("bag/sub/deeper.txt", b"x"), ("__MACOSX/bag/._metadata.yaml", b"junk"),
    ])
    table = read_rosbag(evil, file="evil.zip", topic="/wrench")
    assert table.channels[0] == "Fx"
    assert sorted(p.name for p in upload_dir.iterdir()) == ["evil.zip"]
    assert not list(tmp_path.rglob("escaped.txt")) and not Path("/abs.txt").exists()
    assert list(private.iterdir()) == []  # the private temporary directory is gone
    with pytest.raises(RecordingError):
        read_rosbag(b"garbage", file="x.mcap", topic="/wrench")
    assert list(private.iterdir()) == []


def _bag_cases(bags, tmp_path):
    mcap = bags["rec.mcap"].read_bytes()
    db3 = bags["rec.db3"].read_bytes()
    no_meta = tmp_path / "no_meta.zip"
    with zipfile.ZipFile(no_meta, "w") as archive:
        archive.writestr("bag/readme.txt", "hello")
    two = tmp_path / "two.zip"
    with zipfile.ZipFile(two, "w") as archive:
        archive.writestr("a/metadata.yaml", "x")
        archive.writestr("b/metadata.yaml", "x")
    missing = tmp_path / "missing.zip"
    with zipfile.ZipFile(bags["rec_db3.zip"]) as src, zipfile.ZipFile(missing, "w") as dst:
        dst.writestr("bag/metadata.yaml", src.read("bag/metadata.yaml"))
    bad_yaml = tmp_path / "bad_yaml.zip"
    with zipfile.ZipFile(bad_yaml, "w") as archive:
        archive.writestr("metadata.yaml", "rosbag2_bagfile_information: [unclosed")
    return [
        # (id, source, file, topic, where, text in the message)
        ("unknown topic", mcap, "rec.mcap", "/nope", {"field": "topic"},
         f"/wrench ({WRENCH})"),
        ("no topic", mcap, "rec.mcap", None, {"field": "topic"}, "/joints (sensor_msgs"),
        ("wrong type", db3, "rec.db3", "/chatter", {"field": "topic"},
         "std_msgs/msg/String"),
        ("empty topic", mcap, "rec.mcap", "/empty", {"field": "topic"}, "no messages"),
        ("no effort", mcap, "rec.mcap", "/joints_no_effort", {"row": 1}, "without effort"),
        ("renamed joints", db3, "rec.db3", "/joints_renamed", {"row": 3}, "gripper"),
        ("random bytes", os.urandom(3000), "rec.mcap", "/wrench", {}, "not a ROS 2 bag"),
        ("empty", b"", "rec.db3", "/wrench", {}, "empty"),
        ("truncated mcap", mcap[: len(mcap) // 2], "rec.mcap", "/wrench", {}, "readable"),
        ("truncated db3", db3[: len(db3) // 3], "rec.db3", "/wrench", {}, "readable"),
        ("corrupt mcap", mcap[:8] + os.urandom(len(mcap) - 8), "rec.mcap", "/wrench", {},
         ""),
        ("corrupt zip", b"PK\x03\x04" + os.urandom(200), "rec.zip", "/wrench", {}, "zip"),
        ("zip without bag", no_meta, "no_meta.zip", "/wrench", {}, "metadata.yaml"),
        ("zip of two bags", two, "two.zip", "/wrench", {}, "one bag"),
        ("zip without storage", missing, "missing.zip", "/wrench", {}, "missing"),
        ("bad metadata", bad_yaml, "bad_yaml.zip", "/wrench", {}, "readable"),
        ("single message needs a rate", None, "one.mcap", "/w",
         {"field": "sample_rate_hz"}, ""),
        ("rate disagrees", mcap, "rec.mcap", "/wrench", {"field": "sample_rate_hz"},
         "250"),
    ]


def test_malformed_bags_are_located(bags, tmp_path):
    ts = get_typestore(Stores.ROS2_HUMBLE)
    one = tmp_path / "one"
    with Writer(one, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection("/w", WRENCH, typestore=ts)
        writer.write(conn, 5, ts.serialize_cdr(_wrench(ts, SEC0 * NS, np.ones(6)), WRENCH))
        # 5 messages each: a NaN force, a stamp going back, a stamp missing
        nan, back, unset = (writer.add_connection(t, WRENCH, typestore=ts)
                            for t in ("/nan", "/back", "/unset"))
        for k in range(5):
            ns = SEC0 * NS + k * 4_000_000
            values = np.ones(6)
            values[1] = math.nan if k == 3 else 1.0
            writer.write(nan, ns, ts.serialize_cdr(_wrench(ts, ns, values), WRENCH))
            writer.write(back, ns, ts.serialize_cdr(
                _wrench(ts, ns - (8_000_000 if k == 2 else 0), np.ones(6)), WRENCH))
            writer.write(unset, ns, ts.serialize_cdr(
                _wrench(ts, 0 if k == 4 else ns, np.ones(6)), WRENCH))
    (one_mcap,) = one.glob("*.mcap")
    cases = [
        ("nan", None, "one.mcap", "/nan", {"row": 4, "column": "Fy"}, "non-finite"),
        ("back", None, "one.mcap", "/back", {"row": 3}, "strictly increase"),
        ("unset", None, "one.mcap", "/unset", {"row": 5}, "header.stamp is zero"),
    ]
    for name, source, file, topic, where, text in _bag_cases(bags, tmp_path) + cases:
        rate = 100 if name == "rate disagrees" else None
        with pytest.raises(RecordingError) as info:
            read_rosbag(one_mcap if source is None else source, file=file, topic=topic,
                        sample_rate_hz=rate)
        assert_located(info.value, file, **where)
        assert text in str(info.value), name
        assert "transient-bag-" not in str(info.value), name  # no private paths leak
    table = read_rosbag(one_mcap, file="one.mcap", topic="/w", sample_rate_hz=50)
    assert table.data.shape == (1, 6) and table.sample_rate_hz == 50.0


def test_read_table_dispatch(bags):
    with pytest.raises(RecordingError) as info:
        read_table(bags["rec_mcap.zip"], file="rec_mcap.zip")
    assert_located(info.value, "rec_mcap.zip", field="topic")
    with pytest.raises(RecordingError) as info:
        read_table(b"a\n1\n", file="rec.csv", topic="/wrench")
    assert_located(info.value, "rec.csv", field="topic")
    with pytest.raises(RecordingError) as info:
        read_table(bags["rec.mcap"], file="rec.mcap")
    assert_located(info.value, "rec.mcap", field="topic")
    assert "/wrench_jitter" in str(info.value)
    with pytest.raises(RecordingError) as info:
        read_table(b"", file="rec.bag", topic="/wrench")
    assert ".parquet" in str(info.value) and ".mcap" in str(info.value)
    table = read_table(bags["rec.db3"], file="REC.DB3", topic="/wrench")
    assert table.n_samples == 500


def _mutations(content: bytes, seeds: int, max_flips: int):
    for seed in range(seeds):
        rng = np.random.default_rng(seed)
        mutated = bytearray(content)
        for pos in rng.integers(0, len(mutated), size=rng.integers(1, max_flips + 1)):
            mutated[pos] = int(rng.integers(0, 256))
        yield bytes(mutated)


def test_corrupted_parquet_never_raises_a_library_error():
    content = parquet_bytes(pa.table({"t": np.arange(200) / 100.0, "a": RNG.normal(size=200),
                                      "b": np.arange(200)}))
    for mutated in _mutations(content, 150, 20):
        try:
            read_parquet(mutated, file="f.parquet")
        except RecordingError as err:
            assert err.file == "f.parquet"


@pytest.mark.parametrize("form", ["rec.mcap", "rec.db3", "rec_mcap.zip"])
def test_corrupted_bags_never_raise_a_library_error(bags, form):
    content = bags[form].read_bytes()
    for mutated in _mutations(content, 40, 8):
        try:
            read_rosbag(mutated, file=form, topic="/joints")
        except RecordingError as err:
            assert err.file == form
