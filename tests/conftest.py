"""Shared fixtures: small real datasets (simulated recordings, few channels)."""

import pytest

from core.recordings import Dataset, Recording
from core.simulation import simulate


def narrow(dataset: Dataset, channels: tuple[str, ...]) -> Dataset:
    """The same recordings restricted to ``channels`` (fewer subsets to search)."""
    index = [dataset.channels.index(c) for c in channels]
    return Dataset(tuple(
        Recording(r.name, r.data[:, index], channels, r.sample_rate_hz, r.group, r.events)
        for r in dataset
    ), dataset.name)


@pytest.fixture(scope="session")
def tiny_snap() -> Dataset:
    """6 parts × 2 recordings of the snap motion, channels Fz, Tx, Ty."""
    return narrow(simulate("snap", parts=6, per_part=2, seed=2), ("Fz", "Tx", "Ty"))
