"""Recordings, events and datasets (SPEC §2): the data model, readers and the folder format."""

from .folder import LABELS_FILE, load_folder, load_recording, write_folder
from .formats import BAG_SUFFIXES, SUFFIXES, read_table
from .model import Dataset, Event, Recording, RecordingError
from .parquet import read_parquet
from .readers import RATE_TOLERANCE, TIME_COLUMNS, Table, read_csv, read_npz
from .rosbag import JITTER_TOLERANCE, MAX_GAP_PERIODS, MESSAGE_TYPES, read_rosbag

__all__ = [
    "BAG_SUFFIXES",
    "JITTER_TOLERANCE",
    "LABELS_FILE",
    "MAX_GAP_PERIODS",
    "MESSAGE_TYPES",
    "RATE_TOLERANCE",
    "SUFFIXES",
    "TIME_COLUMNS",
    "Dataset",
    "Event",
    "Recording",
    "RecordingError",
    "Table",
    "load_folder",
    "load_recording",
    "read_csv",
    "read_npz",
    "read_parquet",
    "read_rosbag",
    "read_table",
    "write_folder",
]
