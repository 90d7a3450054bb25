"""The upload formats by file suffix (SPEC §2): :func:`read_table` reads a file as the format
its name says. A new format is one reader module plus one branch here; every reader returns
a :class:`~.readers.Table` or raises :class:`~.model.RecordingError`.
"""

from __future__ import annotations

from pathlib import Path

from .model import RecordingError
from .parquet import read_parquet
from .readers import NO_TIME_SPEC, Source, Table, TimeSpec, read_csv, read_npz
from .rosbag import read_rosbag

#: The suffixes :func:`read_table` understands without a topic (also those of labels.json).
SUFFIXES = (".csv", ".npz", ".parquet")
#: The suffixes :func:`read_table` reads as ROS 2 bags: a .mcap or .db3 storage file, or a
#: .zip of the bag directory (a .zip only when a topic is given).
BAG_SUFFIXES = (".mcap", ".db3", ".zip")


def read_table(
    source: Source,
    *,
    file: str,
    sample_rate_hz: float | None = None,
    topic: str | None = None,
    time: TimeSpec = NO_TIME_SPEC,
) -> Table:
    """Read ``source`` as the format named by the suffix of ``file``.

    .csv, .npz and .parquet are tables; .mcap and .db3 are ROS 2 bag storage files and
    need ``topic`` (without one, the error lists the bag's topics); a .zip is read as a
    zipped ROS 2 bag directory when ``topic`` is given. A ``topic`` for a table format is
    refused (``field="topic"``). ``time`` (CSV and Parquet; NPZ only its fallback rate)
    says where the time base is.
    """
    suffix = Path(str(file)).suffix.lower()
    if suffix in BAG_SUFFIXES and (topic is not None or suffix != ".zip"):
        return read_rosbag(source, file=file, topic=topic, sample_rate_hz=sample_rate_hz)
    if suffix == ".zip":
        raise RecordingError(
            "a .zip is read as a ROS 2 bag directory, which needs a topic", file=file,
            field="topic",
        )
    if suffix in SUFFIXES and topic is not None:
        raise RecordingError(
            f"a topic applies only to ROS 2 bags ({', '.join(BAG_SUFFIXES)}), not to "
            f"{suffix} files", file=file, field="topic",
        )
    if suffix not in (".csv", ".parquet") and (time.column or time.unit):
        which = "time_column" if time.column else "time_unit"
        raise RecordingError(f"{which} applies to CSV and Parquet files, not to {suffix} "
                             "files (an NPZ's 't' is in seconds)", file=file, field=which)
    if suffix == ".csv":
        return read_csv(source, file=file, sample_rate_hz=sample_rate_hz, time=time)
    if suffix == ".npz":
        return read_npz(source, file=file,
                        sample_rate_hz=sample_rate_hz or time.fallback_rate_hz)
    if suffix == ".parquet":
        return read_parquet(source, file=file, sample_rate_hz=sample_rate_hz, time=time)
    raise RecordingError(
        f"unsupported file type {suffix or '(no suffix)'!r}; expected one of "
        f"{', '.join(SUFFIXES + BAG_SUFFIXES)} (a .zip as a ROS 2 bag with a topic)",
        file=file,
    )
