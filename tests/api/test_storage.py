"""The content-addressed artifact store, on real files in tmp_path."""

import hashlib
import os
import time
from pathlib import Path

import anyio
import pytest

from api.errors import NotFound, PayloadTooLarge
from api.storage import ArtifactStore, InvalidDigest


@pytest.fixture
def anyio_backend():
    return "asyncio"


@pytest.fixture
def store(tmp_path) -> ArtifactStore:
    return ArtifactStore(tmp_path / "data")


def blobs(store: ArtifactStore) -> list[Path]:
    return sorted(p for p in store.root.glob("??/*") if p.is_file())


def temps(store: ArtifactStore) -> list[Path]:
    return sorted(store.tmp_dir.iterdir())


async def chunks_of(data: bytes, size: int = 1000):
    for i in range(0, len(data), size):
        yield data[i:i + size]


def age(path: Path, seconds: float) -> None:
    t = time.time() - seconds
    os.utime(path, (t, t))


def test_put_bytes_is_content_addressed_and_idempotent(store):
    data = b"x,y\n1,2\n"
    sha = hashlib.sha256(data).hexdigest()
    first = store.put_bytes(data)
    second = store.put_bytes(data)
    assert first == second
    assert first.sha256 == sha and first.size == len(data)
    assert first.path == store.root / sha[:2] / sha
    assert blobs(store) == [first.path] and temps(store) == []
    assert store.exists(sha) and store.path_of(sha) == first.path
    with store.open(sha) as f:
        assert f.read() == data


def test_put_file_copies_and_deduplicates_with_put_bytes(store, tmp_path):
    src = tmp_path / "client name; rm -rf.csv"
    src.write_bytes(os.urandom(3 << 20))
    blob = store.put_file(src)
    assert src.exists()  # the source is copied, not moved
    assert blob.path.read_bytes() == src.read_bytes()
    assert blob.path.name == hashlib.sha256(src.read_bytes()).hexdigest()
    assert store.put_bytes(src.read_bytes()) == blob
    assert blobs(store) == [blob.path] and temps(store) == []


@pytest.mark.anyio
async def test_write_stream_same_bytes_twice_gives_one_blob(store):
    data = os.urandom(100_000)
    a = await store.write_stream(chunks_of(data), max_bytes=len(data))
    b = await store.write_stream(chunks_of(data, 7777), max_bytes=len(data))
    assert a == b and a.sha256 == hashlib.sha256(data).hexdigest() and a.size == len(data)
    assert blobs(store) == [a.path] and temps(store) == []
    assert a.path.read_bytes() == data


@pytest.mark.anyio
async def test_write_stream_over_the_cap_stops_early_and_leaves_nothing(store):
    consumed = 0

    async def endless():
        nonlocal consumed
        chunk = b"\0" * 65536
        while True:
            consumed += 1
            yield chunk

    with pytest.raises(PayloadTooLarge) as err:
        await store.write_stream(endless(), max_bytes=1_000_000)
    assert err.value.status == 413
    assert consumed == 1_000_000 // 65536 + 1  # stopped at the first chunk past the cap
    assert blobs(store) == [] and temps(store) == []


@pytest.mark.anyio
async def test_write_stream_exactly_at_the_cap_is_accepted(store):
    blob = await store.write_stream(chunks_of(b"a" * 5000), max_bytes=5000)
    assert blob.size == 5000 and temps(store) == []


@pytest.mark.anyio
async def test_write_stream_failing_source_leaves_nothing(store):
    async def broken():
        yield b"partial"
        raise ConnectionResetError("client went away")

    with pytest.raises(ConnectionResetError):
        await store.write_stream(broken(), max_bytes=100)
    assert blobs(store) == [] and temps(store) == []


def test_commit_temp_places_a_hashed_temp_file(store):
    data = b"streamed elsewhere"
    sha = hashlib.sha256(data).hexdigest()
    path, out = store.new_temp()
    with out:
        out.write(data)
    assert path.parent == store.tmp_dir
    blob = store.commit_temp(path, sha, len(data))
    assert blob.path.read_bytes() == data and not path.exists()
    # the same content again: the temp file is dropped, the blob kept
    path2, out2 = store.new_temp()
    with out2:
        out2.write(data)
    assert store.commit_temp(path2, sha) == blob
    assert not path2.exists() and blobs(store) == [blob.path]


def test_commit_temp_refuses_files_outside_tmp_and_wrong_sizes(store, tmp_path):
    outside = tmp_path / "elsewhere"
    outside.write_bytes(b"x")
    sha = hashlib.sha256(b"x").hexdigest()
    with pytest.raises(ValueError):
        store.commit_temp(outside, sha)
    path, out = store.new_temp()
    with out:
        out.write(b"x")
    with pytest.raises(ValueError):
        store.commit_temp(path, sha, size=2)
    assert blobs(store) == []


@pytest.mark.parametrize("bad", [
    "", "../../etc/passwd", "a" * 63, "a" * 65, "A" * 64, "g" * 64, "a" * 64 + "\n",
    "/" + "a" * 63, "..", None, 123,
])
def test_digests_are_validated_before_touching_the_filesystem(store, bad):
    for call in (store.path_of, store.exists, store.open):
        with pytest.raises(InvalidDigest) as err:
            call(bad)
        assert err.value.status == 400
    with pytest.raises(InvalidDigest):
        store.sweep([bad])


def test_open_missing_blob_is_not_found(store):
    with pytest.raises(NotFound):
        store.open("0" * 64)
    assert not store.exists("0" * 64)


def test_sweep_removes_only_unreferenced_old_blobs_and_stale_temps(store):
    keep = store.put_bytes(b"referenced")
    drop = store.put_bytes(b"orphan")
    fresh_orphan = store.put_bytes(b"orphan, but just written")  # row may be committing
    for blob in (keep, drop):
        age(blob.path, 7200)
    stale_temp, out = store.new_temp()
    out.close()
    age(stale_temp, 7200)
    fresh_temp, out = store.new_temp()  # an upload in flight
    out.write(b"half an upload")
    out.close()
    stranger = store.root / "README"  # not the store's naming: left alone
    stranger.write_text("hi")
    age(stranger, 7200)

    removed = store.sweep([keep.sha256], older_than_s=3600)

    assert sorted(removed) == sorted([drop.sha256, f"tmp/{stale_temp.name}"])
    assert keep.path.exists() and fresh_orphan.path.exists() and not drop.path.exists()
    assert fresh_temp.exists() and not stale_temp.exists() and stranger.exists()
    # with no grace period the in-flight ones go too; the referenced blob never does
    assert sorted(store.sweep([keep.sha256], older_than_s=-1)) == sorted(
        [fresh_orphan.sha256, f"tmp/{fresh_temp.name}"])
    assert blobs(store) == [keep.path] and temps(store) == []


def test_sweep_everything_unreferenced_with_zero_grace(store):
    keep = store.put_bytes(b"keep")
    drop = store.put_bytes(b"drop")
    assert store.sweep([keep.sha256], older_than_s=-1) == [drop.sha256]
    assert blobs(store) == [keep.path]


def test_reupload_refreshes_an_old_blob_so_the_sweeper_spares_it(store):
    blob = store.put_bytes(b"uploaded long ago, row deleted since")
    age(blob.path, 7200)
    again = store.put_bytes(b"uploaded long ago, row deleted since")  # row about to commit
    assert again == blob
    assert store.sweep([], older_than_s=3600) == []
    assert blob.path.exists()


def test_sweep_does_not_follow_symlinks(store, tmp_path):
    victim = tmp_path / "victim"
    victim.write_text("precious")
    sha = "ab" + "c" * 62
    (store.root / "ab").mkdir()
    (store.root / "ab" / sha).symlink_to(victim)
    age(victim, 7200)
    assert store.sweep([], older_than_s=-1) == []
    assert victim.read_text() == "precious"


@pytest.mark.anyio
async def test_concurrent_identical_streams_give_one_blob(store):
    data = os.urandom(200_000)
    results = []

    async def upload():
        results.append(await store.write_stream(chunks_of(data, 4096), max_bytes=len(data)))

    async with anyio.create_task_group() as tg:
        for _ in range(8):
            tg.start_soon(upload)
    assert len({r.path for r in results}) == 1
    assert blobs(store) == [results[0].path] and temps(store) == []
    assert results[0].path.read_bytes() == data
