"""The ROS 2 bag reader of SPEC §2: one topic of a bag becomes a :class:`Table`.

An upload is one file, so a bag arrives as a ``.zip`` of the bag directory (metadata.yaml
beside its .db3/.mcap storage files, at the top of the archive or in one folder), as a
single ``.mcap`` file or as a single ``.db3`` file. The kind is recognised from the
content (zip, MCAP and SQLite magic bytes), not from the name. Everything the reader must
put on disk goes to a private temporary directory under generated names (the members of
a zip keep their names only after checking they are plain file names) and is removed
before returning.

Topics
------
- ``geometry_msgs/msg/WrenchStamped`` gives the channels ``Fx Fy Fz Tx Ty Tz``.
- ``sensor_msgs/msg/JointState`` gives one channel per joint, named after the joint,
  holding its effort. Every message must carry an effort per joint and the same joint
  names in the same order.

Messages are deserialised with the bag's own message definitions when it carries them
(MCAP, and .db3 of rosbag2 schema 4 and later) unless they hash to the ROS 2 Humble
definitions, else with :data:`Stores.ROS2_HUMBLE <rosbags.typesys.Stores>`.

Time
----
Sample times are ``header.stamp``; when every stamp of the topic is zero, the bag's
receive times are used instead. Times must strictly increase (in bag order). When every
period is within :data:`~core.recordings.readers.RATE_TOLERANCE` (1 %) of the median the
samples are used as they are (rate and caller's rate agreement as for a CSV time column).
Otherwise, when every period is within :data:`JITTER_TOLERANCE` of the median and none
exceeds :data:`MAX_GAP_PERIODS` median periods, the channels are resampled linearly onto
a uniform grid at the median rate (the caller's ``sample_rate_hz`` if given and within
1 % of it) from the first sample on; else the bag is refused naming the message. ``t0``
is the first time in seconds (ROS time, usually since the epoch).

Errors name the file; ``row`` is the 1-based number of the message within the topic (in
bag order) and ``column`` the channel where one applies; errors about the topic choice
have ``field="topic"`` and list the bag's topics with their types.
"""

from __future__ import annotations

import functools
import math
import os
import re
import shutil
import stat
import tempfile
import zipfile
from pathlib import Path, PurePosixPath
from typing import Any

import numpy as np
from rosbags.interfaces import MessageDefinitionFormat
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from .model import RecordingError, _check_unique_channels, check_expansion
from .readers import (
    RATE_TOLERANCE,
    Source,
    Table,
    _check_finite,
    _describe,
    _shorten,
    _table,
    agreed_rate,
    check_sample_rate,
    irregular_periods,
    nominal_rate,
    time_base,
)

WRENCH_STAMPED = "geometry_msgs/msg/WrenchStamped"
JOINT_STATE = "sensor_msgs/msg/JointState"
#: The message types a topic may have, and the channels of a WrenchStamped topic.
MESSAGE_TYPES = (WRENCH_STAMPED, JOINT_STATE)
WRENCH_CHANNELS = ("Fx", "Fy", "Fz", "Tx", "Ty", "Tz")

#: Largest relative deviation of a period from the median that is still resampled.
JITTER_TOLERANCE = 0.25
#: Largest period, in median periods, that is still resampled (a longer one is a gap).
#: With JITTER_TOLERANCE at 25 % a period over 1.25 median periods is refused already;
#: the gap limit matters only if the jitter tolerance is raised above 50 %.
MAX_GAP_PERIODS = 1.5
#: Largest total uncompressed size of the bag files taken from a zip.
MAX_BAG_BYTES = 4 << 30
#: Largest metadata.yaml taken from a zip (it is parsed as YAML).
MAX_METADATA_BYTES = 1 << 20
#: How many topics an error message lists at most.
MAX_LISTED_TOPICS = 20

_METADATA = "metadata.yaml"
_MAGIC = {b"PK\x03\x04": ".zip", b"PK\x05\x06": ".zip", b"\x89MCAP0\r\n": ".mcap",
          b"SQLite format 3\x00": ".db3"}
# A zip member taken into the bag directory: a plain file name, no separators, not hidden.
_PLAIN_NAME = re.compile(r"[\w+-][\w .+-]{0,254}")
_COPY_CHUNK = 1 << 20


def read_rosbag(
    source: Source,
    *,
    file: str,
    topic: str | None,
    sample_rate_hz: float | None = None,
) -> Table:
    """Read ``topic`` of a ROS 2 bag uploaded as a zip of its directory, a .mcap or a .db3.

    ``source`` is a path, bytes or a binary file object; ``file`` its name for errors.
    ``topic=None`` raises a :class:`RecordingError` listing the bag's topics.
    """
    rate = check_sample_rate(sample_rate_hz, file=file)
    with tempfile.TemporaryDirectory(prefix="transient-bag-") as tmp:
        bag = _materialise(source, Path(tmp), file)
        try:
            stamps, data, channels = _read_topic(bag, topic, file)
        except RecordingError as exc:
            if tmp not in exc.problem:
                raise
            problem = exc.problem.replace(f"{tmp}{os.sep}", "").replace(tmp, ".")
            raise RecordingError(problem, file=exc.file, row=exc.row, column=exc.column,
                                 field=exc.field) from None
    return _time_base(stamps, data, channels, rate, topic, file)


# --------------------------------------------------------------------------- the upload


def _materialise(source: Source, tmp: Path, file: str) -> Path:
    """A path rosbags can open (a bag directory, ``*.mcap`` or ``*.db3``), inside ``tmp``
    unless ``source`` is the caller's own path of a bag directory."""
    owned = not isinstance(source, str | os.PathLike)
    if not owned:
        upload = Path(source)
        if upload.is_dir() and (upload / _METADATA).is_file():
            return upload  # a bag directory on the server's side, read in place
        try:
            with open(upload, "rb") as f:
                head = f.read(16)
        except OSError as exc:
            raise RecordingError(f"cannot be read: {exc}", file=file) from None
    else:
        upload = tmp / "upload"
        if isinstance(source, bytes | bytearray | memoryview):
            upload.write_bytes(source)
        else:
            read = getattr(source, "read", None)
            if read is None:
                raise TypeError(
                    f"source must be a path, bytes or a binary file object, not {source!r}"
                )
            with open(upload, "wb") as f:
                while chunk := read(_COPY_CHUNK):
                    if not isinstance(chunk, bytes | bytearray | memoryview):
                        raise TypeError("source must be opened in binary mode")
                    f.write(chunk)
        with open(upload, "rb") as f:
            head = f.read(16)
    if not head:
        raise RecordingError("file is empty", file=file)
    kind = next((k for magic, k in _MAGIC.items() if head.startswith(magic)), None)
    if kind is None:
        raise RecordingError(
            "not a ROS 2 bag: expected a zip of the bag directory, an MCAP file or a "
            "SQLite (.db3) file", file=file,
        )
    if kind == ".zip":
        return _extract_zip(upload, tmp, file)
    return _place(upload, tmp / f"bag{kind}", owned=owned)


def _place(upload: Path, target: Path, *, owned: bool) -> Path:
    """``upload`` at ``target``: moved when it is our copy, else linked (or copied)."""
    if owned:
        upload.replace(target)
        return target
    try:
        target.symlink_to(upload.resolve())
    except OSError:
        shutil.copyfile(upload, target)
    return target


def _extract_zip(upload: Path, tmp: Path, file: str) -> Path:
    try:
        archive = zipfile.ZipFile(upload)
    except (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, ValueError) as exc:
        raise RecordingError(f"not a readable zip archive: {exc}", file=file) from None
    with archive:
        members = [
            info for info in archive.infolist()
            if not info.is_dir() and not info.filename.startswith("__MACOSX/")
        ]
        metas = [m for m in members if PurePosixPath(m.filename).name == _METADATA]
        if len(metas) > 1:
            listed = ", ".join(repr(m.filename) for m in metas[:5])
            raise RecordingError(
                f"the zip holds {len(metas)} bags ({listed}); upload one bag per file",
                file=file,
            )
        if not metas:
            storages = [m for m in members
                        if m.filename.lower().endswith((".mcap", ".db3"))]
            if len(storages) != 1:
                raise RecordingError(
                    f"the zip holds no {_METADATA}: expected a zip of a ROS 2 bag directory",
                    file=file,
                )
            kind = PurePosixPath(storages[0].filename.lower()).suffix
            return _extract_member(archive, storages[0], tmp / f"bag{kind}", file,
                                   MAX_BAG_BYTES)

        prefix = metas[0].filename[: -len(_METADATA)]
        if prefix and not prefix.endswith("/"):
            raise RecordingError(f"the zip holds no {_METADATA}", file=file)
        bag = tmp / "bag"
        bag.mkdir()
        selected = [m for m in members
                    if m.filename.startswith(prefix) and "/" not in m.filename[len(prefix):]]
        total = sum(m.file_size for m in selected)
        if total > MAX_BAG_BYTES:
            raise RecordingError(
                f"the bag is {total} bytes uncompressed, above the limit of {MAX_BAG_BYTES}",
                file=file,
            )
        for member in selected:
            name = member.filename[len(prefix):]
            if not _PLAIN_NAME.fullmatch(name) or _is_symlink(member):
                continue  # never written; a storage file of that name is then "missing"
            limit = MAX_METADATA_BYTES if name == _METADATA else MAX_BAG_BYTES
            _extract_member(archive, member, bag / name, file, limit)
    return bag


def _is_symlink(member: zipfile.ZipInfo) -> bool:
    return stat.S_ISLNK(member.external_attr >> 16)


def _extract_member(
    archive: zipfile.ZipFile, member: zipfile.ZipInfo, target: Path, file: str, limit: int
) -> Path:
    if member.flag_bits & 0x1:
        raise RecordingError(f"zip member {member.filename!r} is encrypted", file=file)
    if member.file_size > limit:
        raise RecordingError(
            f"zip member {member.filename!r} is {member.file_size} bytes uncompressed, "
            f"above the limit of {limit}", file=file,
        )
    check_expansion(member.file_size, member.compress_size, f"zip member {member.filename!r}",
                    file)
    written = 0
    try:
        with archive.open(member) as src, open(target, "xb") as dst:
            while chunk := src.read(_COPY_CHUNK):
                written += len(chunk)
                if written > limit:
                    raise RecordingError(
                        f"zip member {member.filename!r} exceeds {limit} bytes", file=file
                    )
                dst.write(chunk)
    except RecordingError:
        raise
    except FileExistsError:
        raise RecordingError(f"zip member {member.filename!r} appears twice",
                             file=file) from None
    except Exception as exc:  # BadZipFile (CRC), zlib.error, EOFError, NotImplementedError
        raise RecordingError(
            f"zip member {member.filename!r} cannot be extracted: {_describe(exc)}",
            file=file,
        ) from None
    return target


# --------------------------------------------------------------------------- messages


def _read_topic(
    bag: Path, topic: str | None, file: str
) -> tuple[np.ndarray, np.ndarray, tuple[str, ...]]:
    """(int64 times in ns, float64 samples N×C, channel names) of ``topic``."""
    try:
        with Reader(bag) as reader:
            connections = [c for c in reader.connections if c.topic == topic]
            msgtype = _check_topic(reader, topic, connections, file)
            typestore = _typestore(connections, msgtype)
            extract = _wrench if msgtype == WRENCH_STAMPED else _JointEfforts()
            stamps: list[int] = []
            received: list[int] = []
            rows: list[Any] = []
            number = 0
            for number, (_, timestamp, raw) in enumerate(reader.messages(connections), 1):
                try:
                    message = typestore.deserialize_cdr(raw, msgtype)
                    stamp = message.header.stamp
                    stamps.append(int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec))
                    rows.append(extract(message, number, file))
                except RecordingError:
                    raise
                except Exception as exc:  # SerdeError, a foreign definition without fields
                    raise RecordingError(
                        f"message cannot be read as {msgtype}: {_describe(exc)}",
                        file=file, row=number,
                    ) from None
                received.append(int(timestamp))
    except RecordingError:
        raise
    except Exception as exc:  # ReaderError, apsw errors, YAML errors, truncated storage
        raise RecordingError(f"not a readable ROS 2 bag: {_describe(exc)}",
                             file=file) from None
    if number == 0:
        raise RecordingError(f"topic {topic!r} has no messages", file=file, field="topic")

    channels = WRENCH_CHANNELS if msgtype == WRENCH_STAMPED else extract.channels
    data = np.array(rows, dtype=np.float64).reshape(number, len(channels))
    _check_finite(data, list(channels), None, None, None, file)
    times = np.array(stamps, dtype=np.int64)
    zero = times == 0
    if zero.all():
        late = [k for k, ns in enumerate(received) if ns >= 2**63]  # uint64 beyond int64
        if late:
            raise RecordingError("receive time out of range", file=file, row=late[0] + 1)
        times = np.array(received, dtype=np.int64)
    elif zero.any():
        raise RecordingError(
            "header.stamp is zero while other messages of the topic carry stamps",
            file=file, row=int(np.flatnonzero(zero)[0]) + 1,
        )
    return times, data, channels


def _check_topic(reader: Reader, topic: str | None, connections: list, file: str) -> str:
    """The message type of ``topic``, else RecordingError listing the bag's topics."""
    if topic is None or not connections:
        problem = ("give the topic to read" if topic is None
                   else f"the bag has no topic {topic!r}")
        raise RecordingError(f"{problem}; {_listing(reader)}", file=file, field="topic")
    types = sorted({c.msgtype for c in connections})
    if len(types) > 1:
        raise RecordingError(f"topic {topic!r} has several message types: {', '.join(types)}",
                             file=file, field="topic")
    if types[0] not in MESSAGE_TYPES:
        raise RecordingError(
            f"topic {topic!r} has type {types[0]}, expected {' or '.join(MESSAGE_TYPES)}; "
            f"{_listing(reader)}", file=file, field="topic",
        )
    return types[0]


def _listing(reader: Reader) -> str:
    topics = sorted({(c.topic, c.msgtype) for c in reader.connections})
    if not topics:
        return "the bag has no topics"
    shown = ", ".join(f"{name} ({msgtype})" for name, msgtype in topics[:MAX_LISTED_TOPICS])
    more = f" and {len(topics) - MAX_LISTED_TOPICS} more" if len(topics) > MAX_LISTED_TOPICS \
        else ""
    return f"available topics: {shown}{more}"


@functools.cache
def _humble() -> Typestore:
    return get_typestore(Stores.ROS2_HUMBLE)


def _typestore(connections: list, msgtype: str) -> Typestore:
    """The bag's own definitions of ``msgtype`` when it carries them (and they differ from
    Humble's), else the ROS 2 Humble typestore."""
    humble = _humble()
    connection = next(
        (c for c in connections if c.msgdef.format != MessageDefinitionFormat.NONE), None
    )
    if connection is None or (connection.digest
                              and connection.digest == humble.hash_rihs01(msgtype)):
        return humble
    try:
        if connection.msgdef.format == MessageDefinitionFormat.MSG:
            types = get_types_from_msg(connection.msgdef.data, msgtype)
        else:
            types = {}
            sep = "=" * 80 + "\n"
            data = connection.msgdef.data
            parts = ([p.split("\n", 1)[1] for p in data.split(sep)[1:]]
                     if data.startswith(f"{sep}IDL: ") else [data])
            for idl in parts:
                types.update(get_types_from_idl(idl))
        store = get_typestore(Stores.EMPTY)
        store.register(types)
    except Exception:  # an unparseable definition: the standard one is the best guess
        return humble
    return store if msgtype in store.fielddefs else humble


def _wrench(message: Any, number: int, file: str) -> tuple[float, ...]:
    force, torque = message.wrench.force, message.wrench.torque
    return tuple(float(v) for v in (force.x, force.y, force.z, torque.x, torque.y, torque.z))


class _JointEfforts:
    """Efforts of JointState messages; the first message fixes the joint names."""

    def __init__(self) -> None:
        self.channels: tuple[str, ...] = ()

    def __call__(self, message: Any, number: int, file: str) -> np.ndarray:
        names = tuple(str(name) for name in message.name)
        effort = np.asarray(message.effort, dtype=np.float64)
        if number == 1:
            if not names:
                raise RecordingError("JointState without joint names", file=file, row=number)
            for k, name in enumerate(names):
                if not name.strip():
                    raise RecordingError(f"joint {k + 1} has a blank name", file=file,
                                         row=number, column=f"#{k + 1}")
            _check_unique_channels(names, file)
            self.channels = names
        elif names != self.channels:
            raise RecordingError(
                f"joint names change: {_shorten(repr(list(names)), 120)} after "
                f"{_shorten(repr(list(self.channels)), 120)}", file=file, row=number,
            )
        if effort.shape != (len(names),):
            problem = ("JointState without effort" if effort.size == 0
                       else f"{effort.size} effort values for {len(names)} joints")
            raise RecordingError(problem, file=file, row=number)
        return effort


# --------------------------------------------------------------------------- time


def _time_base(
    times: np.ndarray,
    data: np.ndarray,
    channels: tuple[str, ...],
    rate: float | None,
    topic: str | None,
    file: str,
) -> Table:
    """The table of samples at ``times`` (ns): as they are if uniform, else resampled."""
    t0 = float(times[0]) * 1e-9
    what = f"message times of topic {topic!r}"
    d_ns = np.diff(times)
    back = np.flatnonzero(d_ns <= 0)
    if back.size:
        i = int(back[0])
        raise RecordingError(
            f"time does not strictly increase ({int(times[i + 1])} ns after {int(times[i])} ns)",
            file=file, row=i + 2,
        )
    t = (times - times[0]).astype(np.float64) * 1e-9
    if times.size < 2:
        rate, _ = time_base(t, scale=1.0, sample_rate_hz=rate, file=file, what=what)
        return _table(data, channels, rate, t0)
    d = d_ns.astype(np.float64) * 1e-9
    _, off = irregular_periods(d, RATE_TOLERANCE)
    if not off.size:
        rate, _ = time_base(t, scale=1.0, sample_rate_hz=rate, file=file, what=what)
        return _table(data, channels, rate, t0)

    med, jitter = irregular_periods(d, JITTER_TOLERANCE)
    bad = np.union1d(jitter, np.flatnonzero(d > MAX_GAP_PERIODS * med))
    if bad.size:
        i = int(bad[0])
        raise RecordingError(
            f"jitter too large to resample: period {_ms(d[i])} ms vs median {_ms(med)} ms "
            f"at message {i + 2} (resampled up to {JITTER_TOLERANCE:.0%} off the median and "
            f"{MAX_GAP_PERIODS:g} periods)", file=file, row=i + 2,
        )
    estimate = nominal_rate(1.0, med)
    rate = agreed_rate(estimate, rate, file=file, what=what)
    n = math.floor(t[-1] * rate * (1 + 1e-12)) + 1
    grid = np.arange(n, dtype=np.float64) / rate
    resampled = np.empty((n, data.shape[1]), dtype=np.float64)
    for j in range(data.shape[1]):
        resampled[:, j] = np.interp(grid, t, data[:, j])
    return _table(resampled, channels, rate, t0)


def _ms(seconds: float) -> str:
    ms = seconds * 1e3
    return f"{ms:.1f}" if ms >= 1 else f"{ms:.3g}"

