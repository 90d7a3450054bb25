"""Recordings, events and datasets (SPEC §2): the data model, readers and the folder format."""

from .folder import LABELS_FILE, write_folder
from .model import Dataset, Event, Recording, RecordingError

__all__ = ["LABELS_FILE", "Dataset", "Event", "Recording", "RecordingError", "write_folder"]
