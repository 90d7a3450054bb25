"""Prepared data: the split and preprocessing of a job, saved once and memory-mapped."""

import numpy as np
import pytest

from core.config import Settings
from core.preparation import PreparedData
from core.simulation import simulate


@pytest.fixture(scope="module")
def snap():
    return simulate("snap", parts=4, per_part=2, seed=4)


def test_save_and_load_give_the_same_windows_and_digest(snap, tmp_path):
    data = PreparedData.build(snap, "snap", Settings(), seed=1)
    assert not {r.group for r in data.train} & {r.group for r in data.validation}
    data.save(tmp_path)
    loaded = PreparedData.load(tmp_path)
    assert loaded.digest == data.digest
    assert isinstance(loaded.dataset.recordings[0].data.base, np.memmap)
    for a, b in zip(data.windows((2, 4), 5, 2), loaded.windows((2, 4), 5, 2), strict=True):
        np.testing.assert_array_equal(a.X, b.X)
        np.testing.assert_array_equal(a.y, b.y)


def test_the_test_groups_save_and_load_and_older_saves_still_load(snap, tmp_path):
    import hashlib
    import json

    data = PreparedData.build(snap, "snap", Settings(), seed=1)  # 4 groups: 1 for test
    assert len(data.split()["test"]) == 1
    data.save(tmp_path / "new")
    loaded = PreparedData.load(tmp_path / "new")
    assert loaded.split() == data.split() and loaded.digest == data.digest
    # saved before test sets existed: no "test" list, settings without test_fraction
    old = PreparedData.build(snap, "snap", Settings(test_fraction=0.0), seed=1)
    meta = old.meta()
    del meta["settings"]["test_fraction"], meta["digest"]
    digest = hashlib.sha256(json.dumps(meta, sort_keys=True).encode())
    for rec in old.dataset:
        digest.update(rec.data.tobytes())
    legacy = PreparedData.from_parts({**meta, "digest": digest.hexdigest()}, old.samples())
    assert legacy.test is None and legacy.split() == old.split()
    assert [r.name for r in legacy.validation] == [r.name for r in old.validation]


def test_the_digest_changes_with_data_settings_and_seed(snap):
    base = PreparedData.build(snap, "snap", Settings(), seed=1).digest
    assert PreparedData.build(snap, "snap", Settings(), seed=1).digest == base
    assert PreparedData.build(snap, "snap", Settings(), seed=2).digest != base
    assert PreparedData.build(snap, "snap", Settings(cost_fp=10), seed=1).digest != base


def test_a_tampered_save_is_refused(snap, tmp_path):
    PreparedData.build(snap, "snap", seed=0).save(tmp_path)
    samples = np.load(tmp_path / "recordings.npy")
    samples[10, 0] += 1.0
    np.save(tmp_path / "recordings.npy", samples)
    with pytest.raises(ValueError, match="does not match its digest"):
        PreparedData.load(tmp_path)


def test_labels_missing_from_a_split_are_clear_errors(snap):
    with pytest.raises(ValueError, match="no event labelled 'slide'"):
        PreparedData.build(snap, "slide")
