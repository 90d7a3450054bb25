"""Recordings, events and datasets (SPEC §2): the data model, readers and the folder format."""

from .folder import LABELS_FILE, load_folder, load_recording, write_folder
from .model import Dataset, Event, Recording, RecordingError
from .readers import RATE_TOLERANCE, TIME_COLUMNS, Table, read_csv, read_npz, read_table

__all__ = [
    "LABELS_FILE",
    "RATE_TOLERANCE",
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
    "read_table",
    "write_folder",
]
