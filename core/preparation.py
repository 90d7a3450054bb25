"""The prepared data of a training job: split, fitted preprocessing, preprocessed signals.

Built once per job from a dataset, an event label, settings and a seed; identified by a
content hash (:attr:`PreparedData.digest`) over the recordings and everything that shaped
the preparation. :meth:`PreparedData.save` writes it as one ``.npy`` array plus JSON so that
executors can share it between processes by memory map instead of copying it per unit.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .config import Settings
from .preprocessing import Preprocessing, fit_preprocessing
from .recordings import Dataset, Event, Recording
from .training import PreparedRecordings, split_groups
from .windows import WindowSet

_ARRAY, _META = "recordings.npy", "prepared.json"


@dataclass(frozen=True, eq=False)
class PreparedData:
    """Training, validation and test recordings with their preprocessing, for one event
    label. ``test`` is None when the dataset has too few groups for a test set."""

    dataset: Dataset
    label: str
    settings: Settings
    seed: int
    train: Dataset
    validation: Dataset
    test: Dataset | None
    preprocessing: Preprocessing
    digest: str
    _cache: dict = field(default_factory=dict, repr=False)

    @classmethod
    def build(
        cls, dataset: Dataset, label: str, settings: Settings | None = None, seed: int = 0
    ) -> PreparedData:
        """Split by group (S III-A, SPEC §3), resolve ``auto`` modes, fit the preprocessing.

        The recordings are taken in name order (names must be distinct). Nothing of the
        test recordings shapes the preparation: the automatic modes are decided by the
        training and validation recordings, the preprocessing is fitted on training.
        """
        names = [r.name for r in dataset]
        if len(set(names)) != len(names):
            raise ValueError("recording names must be distinct within a dataset")
        if label not in dataset.labels:
            raise ValueError(f"no event labelled {label!r}; labels: {sorted(dataset.labels)}")
        # by name: the result must not depend on the order in which recordings were listed
        dataset = Dataset(tuple(sorted(dataset, key=lambda r: r.name)), dataset.name)
        settings = settings or Settings()
        train, validation, test = (
            [r for r in dataset if r.group in set(groups)]
            for groups in split_groups(dataset.groups, settings.validation_fraction,
                                       settings.test_fraction, seed))
        settings = settings.resolve([*train, *validation], label)
        shortest = min(r.n_samples for r in dataset)
        if settings.offset == "baseline" and settings.baseline_samples >= shortest:
            raise ValueError(f"baseline_samples ({settings.baseline_samples}) must be shorter "
                             f"than the shortest recording ({shortest} samples)")
        for part, name in ((train, "training"), (validation, "validation")):
            if not any(r.event_indices(label).size for r in part):
                raise ValueError(f"the {name} groups hold no event labelled {label!r}")
        preprocessing = fit_preprocessing(
            [r.data for r in train], settings.offset, settings.baseline_samples
        )
        return cls._assemble(dataset, label, settings, seed, {r.name for r in train},
                             {r.name for r in test}, preprocessing)

    @classmethod
    def _assemble(cls, dataset, label, settings, seed, train_names, test_names,
                  preprocessing, stored_settings=None):
        train = dataset.select(n for n in (r.name for r in dataset) if n in train_names)
        test = dataset.select(test_names) if test_names else None
        validation = dataset.select(r.name for r in dataset
                                    if r.name not in train_names and r.name not in test_names)
        meta = _meta(dataset, label, settings, seed, train_names, test_names, preprocessing)
        if stored_settings is not None:  # hash what was stored (settings of older versions)
            meta["settings"] = stored_settings
        digest = hashlib.sha256()
        digest.update(json.dumps(meta, sort_keys=True).encode())
        for rec in dataset:
            digest.update(rec.data.tobytes())
        return cls(dataset, label, settings, seed, train, validation, test, preprocessing,
                   digest.hexdigest())

    @property
    def channels(self) -> tuple[str, ...]:
        return self.dataset.channels

    @property
    def sample_rate_hz(self) -> float:
        return self.dataset.sample_rate_hz

    def part(self, name: str) -> tuple[Recording, ...]:
        """The ``train``, ``validation`` or ``test`` recordings (none without a test set)."""
        part = {"train": self.train, "validation": self.validation, "test": self.test}[name]
        return () if part is None else part.recordings

    def split(self) -> dict[str, list[str]]:
        """The groups of each part (SPEC §5 ``split``)."""
        return {name: sorted({r.group for r in self.part(name)})
                for name in ("train", "validation", "test")}

    def prepared(self, part: str) -> PreparedRecordings:
        """Preprocessed signals of the ``train``, ``validation`` or ``test`` recordings
        (cached)."""
        if part not in self._cache:
            recordings = self.part(part)
            self._cache[part] = PreparedRecordings.build(
                recordings, self.label, self.preprocessing
            )
        return self._cache[part]

    def windows(
        self, channels: Sequence[int], npre: int, npost: int
    ) -> tuple[WindowSet, WindowSet]:
        """Labelled training and validation windows of one geometry (never the test
        recordings: every selection uses these two)."""
        return self.window_set("train", channels, npre, npost), self.window_set(
            "validation", channels, npre, npost)

    def window_set(self, part: str, channels: Sequence[int], npre: int, npost: int
                   ) -> WindowSet:
        """Labelled windows of one part and one geometry."""
        return self.prepared(part).window_set(channels, npre, npost,
                                              self.settings.label_tolerance)

    def save(self, directory: str | Path) -> Path:
        """Write the recordings as one array and the rest as JSON (see :meth:`load`)."""
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        np.save(directory / _ARRAY, self.samples(), allow_pickle=False)
        (directory / _META).write_text(json.dumps(self.meta()))
        return directory

    def samples(self) -> np.ndarray:
        """Every recording's samples, concatenated in dataset order (what :meth:`save` writes)."""
        return np.concatenate([r.data for r in self.dataset])

    def meta(self) -> dict:
        """Everything but the samples, JSON-able, with the digest (see :meth:`from_parts`)."""
        meta = _meta(self.dataset, self.label, self.settings, self.seed,
                     {r.name for r in self.train}, {r.name for r in self.part("test")},
                     self.preprocessing)
        return {**meta, "digest": self.digest}

    @classmethod
    def load(cls, directory: str | Path) -> PreparedData:
        """Read what :meth:`save` wrote, the samples memory-mapped read-only."""
        directory = Path(directory)
        meta = json.loads((directory / _META).read_text())
        samples = np.load(directory / _ARRAY, mmap_mode="r", allow_pickle=False)
        return cls.from_parts(meta, samples, where=str(directory))

    @classmethod
    def from_parts(cls, meta: dict, samples: np.ndarray, where: str = "") -> PreparedData:
        """The prepared data of :meth:`meta` and :meth:`samples` (e.g. a memory map);
        ValueError if they do not hash to the recorded digest."""
        recordings, start = [], 0
        for entry in meta["recordings"]:
            stop = start + entry["n_samples"]
            recordings.append(Recording(
                entry["name"], samples[start:stop], tuple(meta["channels"]),
                meta["sample_rate_hz"], entry["group"],
                tuple(Event(label, index) for label, index in entry["events"]),
            ))
            start = stop
        if start != len(samples):
            raise ValueError(f"prepared data {where}: {len(samples)} samples, "
                             f"the recordings list {start}")
        dataset = Dataset(tuple(recordings), meta["dataset"])
        prepared = cls._assemble(
            dataset, meta["label"], Settings.from_dict(meta["settings"]), meta["seed"],
            set(meta["train"]), set(meta.get("test", ())),
            Preprocessing.from_dict(meta["preprocessing"]), stored_settings=meta["settings"],
        )
        if prepared.digest != meta["digest"]:
            raise ValueError(f"prepared data {where} does not match its digest")
        return prepared


def _meta(dataset, label, settings, seed, train_names, test_names, preprocessing) -> dict:
    test = {"test": sorted(test_names)} if test_names else {}  # (absent before test sets)
    return {
        **test,
        "dataset": dataset.name,
        "label": label,
        "seed": int(seed),
        "settings": settings.to_dict(),
        "channels": list(dataset.channels),
        "sample_rate_hz": dataset.sample_rate_hz,
        "train": sorted(train_names),
        "preprocessing": preprocessing.to_dict(),
        "recordings": [
            {"name": r.name, "group": r.group, "n_samples": r.n_samples,
             "events": [[e.label, e.index] for e in r.events]}
            for r in dataset
        ],
    }
