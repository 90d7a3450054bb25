"""Content-addressed artifact store: raw uploads and normalised arrays, named by sha256.

Layout under ``root``::

    root/ab/ab12…(64 hex)   one immutable blob per distinct content
    root/tmp/<random>       in-flight writes (uploads being streamed, arrays being saved)

A blob is written to a temp file while it is hashed, fsynced, ``os.replace``-d into
place and the directory fsynced; only then may the caller commit a DB row naming it.
Client file names never reach the filesystem. Writing content that is already stored
drops the temp file and refreshes the existing blob's mtime (so a concurrent
:meth:`ArtifactStore.sweep` cannot remove it before the caller's DB row commits).

:meth:`ArtifactStore.sweep` removes blobs no DB row references and stale temp files;
anything modified within ``older_than_s`` is kept, which protects in-flight uploads and
blobs whose row is about to be committed.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import os
import re
import secrets
import stat
import time
from collections.abc import AsyncIterable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

import anyio.to_thread

from api.errors import NotFound, PayloadTooLarge, Problem

_SHA256 = re.compile(r"[0-9a-f]{64}")
_COPY_CHUNK = 1 << 20
TMP_DIR_NAME = "tmp"
LOCK_NAME = ".lock"


class InvalidDigest(Problem):
    """A string that is not a lowercase 64-hex sha256 digest (checked before any file access)."""

    status, title = 400, "Invalid digest"


def check_sha256(sha256: object) -> str:
    """``sha256`` if it is exactly 64 lowercase hex characters, else :class:`InvalidDigest`."""
    if not isinstance(sha256, str) or not _SHA256.fullmatch(sha256):
        shown = sha256[:80] if isinstance(sha256, str) else type(sha256).__name__
        raise InvalidDigest(f"{shown!r} is not a sha256 digest (64 lowercase hex characters)")
    return sha256


@dataclass(frozen=True)
class Blob:
    """A stored blob: its digest, size in bytes and absolute path."""

    sha256: str
    size: int
    path: Path


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _unlink_quietly(path: Path) -> None:
    with contextlib.suppress(FileNotFoundError):
        path.unlink()


class ArtifactStore:
    """Blobs at ``root/sha[:2]/sha``; temp files at ``root/tmp/`` with random names.

    Placing a blob holds a shared ``flock`` on ``root/.lock`` and the sweeper holds it
    exclusively while it checks and removes an entry, so "this blob already exists,
    refresh it" can never interleave with its removal (across processes on one host).
    """

    def __init__(self, root: Path | str) -> None:
        self.root = Path(root).resolve()
        self.tmp_dir = self.root / TMP_DIR_NAME
        self.tmp_dir.mkdir(parents=True, exist_ok=True)
        self._lock_path = self.root / LOCK_NAME

    @contextlib.contextmanager
    def _locked(self, mode: int):
        fd = os.open(self._lock_path, os.O_RDWR | os.O_CREAT, 0o600)
        try:
            fcntl.flock(fd, mode)
            yield
        finally:
            os.close(fd)  # closing releases the lock

    # -- naming -----------------------------------------------------------------------

    def path_of(self, sha256: str) -> Path:
        """Where the blob ``sha256`` lives (validated first; it need not exist)."""
        sha256 = check_sha256(sha256)
        return self.root / sha256[:2] / sha256

    def exists(self, sha256: str) -> bool:
        return self.path_of(sha256).is_file()

    def open(self, sha256: str) -> BinaryIO:
        """The blob opened for binary reading; :class:`NotFound` if it is not stored."""
        path = self.path_of(sha256)
        try:
            return path.open("rb")
        except FileNotFoundError:
            raise NotFound(f"no stored artifact {sha256}", sha256=sha256) from None

    def new_temp(self) -> tuple[Path, BinaryIO]:
        """A fresh temp file in ``tmp/`` (random name, created exclusively) opened for writing."""
        while True:
            path = self.tmp_dir / f"{secrets.token_hex(16)}.part"
            try:
                fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
            except FileExistsError:  # pragma: no cover - 128 random bits
                continue
            return path, os.fdopen(fd, "wb")

    # -- writing ----------------------------------------------------------------------

    def commit_temp(self, temp_path: Path | str, sha256: str, size: int | None = None) -> Blob:
        """Move a finished temp file (hashed by the caller, e.g. the multipart parser) into place.

        The file is fsynced, renamed to its content address and the directory fsynced;
        if that blob already exists the file is dropped (unsynced: it is not kept).
        ``temp_path`` must lie in ``tmp/``. Blocking: from async code call it through
        ``anyio.to_thread.run_sync``.
        """
        sha256 = check_sha256(sha256)
        temp = Path(temp_path)
        if temp.resolve().parent != self.tmp_dir:
            raise ValueError(f"{temp} is not a temp file of this store")
        actual = temp.stat().st_size
        if size is not None and actual != size:
            raise ValueError(f"{temp} holds {actual} bytes, expected {size}")
        dest = self.path_of(sha256)
        with self._locked(fcntl.LOCK_SH):
            if self._refresh(dest):
                _unlink_quietly(temp)
                return Blob(sha256, actual, dest)
        fd = os.open(temp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        return self._place(temp, sha256, actual)

    def _place(self, temp: Path, sha256: str, size: int) -> Blob:
        """Rename the fsynced ``temp`` to the blob path of ``sha256``; drop it if already stored."""
        dest = self.path_of(sha256)
        shard = dest.parent
        with self._locked(fcntl.LOCK_SH):
            if not shard.is_dir():
                shard.mkdir(exist_ok=True)
                _fsync_dir(self.root)
            if self._refresh(dest):
                _unlink_quietly(temp)
            else:
                os.replace(temp, dest)
                _fsync_dir(shard)
        return Blob(sha256, size, dest)

    @staticmethod
    def _refresh(dest: Path) -> bool:
        """Touch an existing blob (a fresh mtime protects it from the sweeper); False if absent."""
        try:
            os.utime(dest)
        except FileNotFoundError:
            return False
        return True

    async def write_stream(self, chunks: AsyncIterable[bytes], *, max_bytes: int) -> Blob:
        """Stream ``chunks`` into the store, hashing as it goes.

        Raises :class:`PayloadTooLarge` as soon as more than ``max_bytes`` have arrived
        (the temp file is deleted; nothing is stored).
        """
        temp, out = self.new_temp()
        digest, size = hashlib.sha256(), 0
        try:
            with out:
                async for chunk in chunks:
                    size += len(chunk)
                    if size > max_bytes:
                        raise PayloadTooLarge(f"upload exceeds the limit of {max_bytes} bytes",
                                              limit=max_bytes)
                    digest.update(chunk)
                    out.write(chunk)
                out.flush()
                await anyio.to_thread.run_sync(os.fsync, out.fileno())
            return await anyio.to_thread.run_sync(self._place, temp, digest.hexdigest(), size)
        except BaseException:
            _unlink_quietly(temp)
            raise

    def put_bytes(self, data: bytes) -> Blob:
        """Store ``data`` (e.g. a normalised array); a no-op if the same bytes are stored."""
        sha256 = hashlib.sha256(data).hexdigest()
        dest = self.path_of(sha256)
        with self._locked(fcntl.LOCK_SH):
            if self._refresh(dest):
                return Blob(sha256, len(data), dest)
        temp, out = self.new_temp()
        try:
            with out:
                out.write(data)
                out.flush()
                os.fsync(out.fileno())
            return self._place(temp, sha256, len(data))
        except BaseException:
            _unlink_quietly(temp)
            raise

    def put_file(self, path: Path | str) -> Blob:
        """Copy the file at ``path`` into the store (hashed while copying); ``path`` is kept."""
        temp, out = self.new_temp()
        digest, size = hashlib.sha256(), 0
        try:
            with out, open(path, "rb") as src:
                while chunk := src.read(_COPY_CHUNK):
                    digest.update(chunk)
                    out.write(chunk)
                    size += len(chunk)
                out.flush()
                os.fsync(out.fileno())
            return self._place(temp, digest.hexdigest(), size)
        except BaseException:
            _unlink_quietly(temp)
            raise

    # -- garbage collection -----------------------------------------------------------

    def sweep(self, referenced: Iterable[str], *, older_than_s: float = 3600) -> list[str]:
        """Remove blobs not in ``referenced`` and temp files, if unmodified for ``older_than_s``.

        Returns what was removed: blob digests, and temp files as ``"tmp/<name>"``.
        Files that do not follow the store's naming (and symlinks) are left alone.
        """
        keep = {check_sha256(s) for s in referenced}
        cutoff = time.time() - older_than_s
        removed: list[str] = []

        def remove_if_stale(entry: os.DirEntry) -> bool:
            with self._locked(fcntl.LOCK_EX):
                try:
                    st = os.stat(entry.path, follow_symlinks=False)
                except FileNotFoundError:
                    return False
                if not (stat.S_ISREG(st.st_mode) and st.st_mtime < cutoff):
                    return False
                _unlink_quietly(Path(entry.path))
                return True

        with os.scandir(self.root) as shards:
            shard_dirs = [e for e in shards if e.is_dir(follow_symlinks=False)
                          and len(e.name) == 2 and all(c in "0123456789abcdef" for c in e.name)]
        for shard in shard_dirs:
            with os.scandir(shard.path) as blobs:
                for entry in blobs:
                    name = entry.name
                    if (_SHA256.fullmatch(name) and name.startswith(shard.name)
                            and name not in keep and remove_if_stale(entry)):
                        removed.append(name)
        with os.scandir(self.tmp_dir) as temps:
            for entry in temps:
                if remove_if_stale(entry):
                    removed.append(f"{TMP_DIR_NAME}/{entry.name}")
        return removed
