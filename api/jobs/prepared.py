"""A job's prepared data in the artifact store, and a per-process cache of it.

The samples are stored once as an ``.npy`` blob and the rest (split, preprocessing,
settings, digest) as a JSON blob that names the samples' hash; the job row holds the JSON
blob's hash. Every process memory-maps the samples straight from the store: nothing is
copied per unit, and a worker loads a job's data once (:class:`PreparedCache`).
"""

from __future__ import annotations

import hashlib
import json
from collections import OrderedDict

import numpy as np
from sqlalchemy import select
from sqlalchemy.orm import Session

from api.datasets.stored import core_recordings
from api.db import Dataset, Recording
from api.storage import ArtifactStore
from core.preparation import PreparedData
from core.recordings import Dataset as CoreDataset


def load_dataset(session: Session, store: ArtifactStore,
                 dataset: Dataset) -> tuple[CoreDataset, list[str]]:
    """The dataset's recordings as a ``core`` dataset, arrays memory-mapped from the store,
    and the sha256 of each recording's upload (sorted: the job's lineage).

    Raises ValueError (e.g. ``RecordingError``) when the dataset holds no recordings."""
    rows = list(session.scalars(select(Recording).where(Recording.dataset_id == dataset.id)
                                .order_by(Recording.created_at, Recording.id)))
    recordings = core_recordings(store, rows)
    return CoreDataset(tuple(recordings), dataset.name), sorted(r.sha256 for r in rows)


def store_prepared(store: ArtifactStore, data: PreparedData) -> tuple[str, str]:
    """Store the samples and the metadata: (metadata sha256, samples sha256); the metadata
    blob names the samples', so its hash alone identifies the whole."""
    temp, out = store.new_temp()
    try:
        with out:
            np.save(out, data.samples(), allow_pickle=False)
        with temp.open("rb") as saved:
            samples_sha = hashlib.file_digest(saved, "sha256").hexdigest()
        store.commit_temp(temp, samples_sha)
    except BaseException:
        temp.unlink(missing_ok=True)
        raise
    meta = {**data.meta(), "samples_sha256": samples_sha}
    return store.put_bytes(json.dumps(meta, sort_keys=True).encode()).sha256, samples_sha


def load_prepared(store: ArtifactStore, sha256: str) -> PreparedData:
    with store.open(sha256) as handle:
        meta = json.load(handle)
    samples = np.load(store.path_of(meta["samples_sha256"]), mmap_mode="r", allow_pickle=False)
    return PreparedData.from_parts(meta, samples, where=sha256)


class PreparedCache:
    """The last few jobs' prepared data in this process, by content hash."""

    def __init__(self, store: ArtifactStore, size: int = 4) -> None:
        self.store = store
        self.size = size
        self._items: OrderedDict[str, PreparedData] = OrderedDict()
        self.loads = 0

    def get(self, sha256: str) -> PreparedData:
        if sha256 in self._items:
            self._items.move_to_end(sha256)
            return self._items[sha256]
        data = load_prepared(self.store, sha256)
        self.loads += 1
        self._items[sha256] = data
        while len(self._items) > self.size:
            self._items.popitem(last=False)
        return data
