"""Open an uploaded zip (bulk upload in the folder format) without trusting it.

:func:`open_zip_safely` validates the whole archive before a single member is
decompressed; :meth:`SafeZip.read` then decompresses with a running byte cap that
does not rely on the sizes the archive declares.

Checks, in order, and their statuses (each a :class:`api.errors.Problem`):

=================================================================  ======
more entries than ``max_members`` (read from the end-of-central-   413
directory record *before* the central directory is parsed), or a
central directory too large for that many entries
not a zip / corrupt central directory                              422
a name that is empty, absolute (``/x``), has a drive letter        422
(``C:``), a backslash, a NUL or other control character, an empty,
``.`` or ``..`` component, or is over 1024 characters
a symlink (``S_IFLNK`` in ``external_attr``) or other non-regular  422
file type; an encrypted member; an unsupported compression method
two members with the same name                                     422
a stored member whose sizes differ; members whose data overlap     422
(the "overlapping files" bomb) or run into the central directory
a member, or all members, declaring more than ``max_total_bytes``  413
``file_size / compress_size`` over ``max_ratio`` for a member or   413
overall (only for sizes over ``ratio_min_bytes``: tiny files of
zeros compress very well and are harmless)
while reading: more bytes than ``max_total_bytes`` in total        413
while reading: a member decompressing to more or fewer bytes than  422
declared, a bad CRC, a corrupt stream
=================================================================  ======

Directories are validated but otherwise ignored; every problem names the member.
"""

from __future__ import annotations

import re
import stat
import struct
import zipfile
import zlib
from collections.abc import Iterator
from pathlib import Path
from typing import BinaryIO

from api.errors import PayloadTooLarge, Unprocessable

MAX_NAME_CHARS = 1024
# Central-directory bytes allowed per entry: the 46-byte fixed header plus a generous
# allowance for name, extra fields and comment (real archives use < 200).
CD_BYTES_PER_ENTRY = 4096
_READ_CHUNK = 1 << 20
_LOCAL_HEADER = 30  # fixed part of a local file header
_SUPPORTED_METHODS = {zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED, zipfile.ZIP_BZIP2,
                      zipfile.ZIP_LZMA}
_CONTROL = re.compile(r"[\x00-\x1f\x7f]")
_DRIVE = re.compile(r"[A-Za-z]:")

_EOCD = struct.Struct("<4s4H2LH")              # end of central directory, 22 bytes
_EOCD_SIG = b"PK\x05\x06"
_ZIP64_LOCATOR = struct.Struct("<4sLQL")       # 20 bytes
_ZIP64_LOCATOR_SIG = b"PK\x06\x07"
_ZIP64_EOCD = struct.Struct("<4sQ2H2L4Q")      # 56 bytes
_ZIP64_EOCD_SIG = b"PK\x06\x06"


class UnsafeZip(Unprocessable):
    """The archive is corrupt or holds something this service will not open."""

    title = "Unsafe or invalid zip archive"


def _end_record(fp: BinaryIO) -> tuple[int, int]:
    """(entries, central-directory size) from the end records, without parsing the directory.

    Like :mod:`zipfile`, a zip64 locator right before the end record wins over it.
    """
    size = fp.seek(0, 2)
    tail_len = min(size, _EOCD.size + 0xFFFF)
    fp.seek(size - tail_len)
    tail = fp.read(tail_len)
    pos = tail.rfind(_EOCD_SIG)
    if pos < 0 or pos + _EOCD.size > len(tail):
        raise UnsafeZip("not a zip archive (no end of central directory record)")
    (_, _, _, _, entries, cd_size, cd_offset, _) = _EOCD.unpack_from(tail, pos)
    eocd = size - tail_len + pos
    zip64_len = _ZIP64_EOCD.size + _ZIP64_LOCATOR.size
    if eocd >= zip64_len:
        fp.seek(eocd - zip64_len)
        block = fp.read(zip64_len)
        if block[_ZIP64_EOCD.size:_ZIP64_EOCD.size + 4] == _ZIP64_LOCATOR_SIG:
            fields = _ZIP64_EOCD.unpack_from(block, 0)
            if fields[0] != _ZIP64_EOCD_SIG:
                raise UnsafeZip("corrupt zip64 end of central directory")
            return fields[7], fields[8]
    if entries == 0xFFFF or cd_size == 0xFFFFFFFF or cd_offset == 0xFFFFFFFF:
        raise UnsafeZip("corrupt zip64 end of central directory")
    return entries, cd_size


def _check_name(info: zipfile.ZipInfo) -> None:
    raw = info.orig_filename  # zipfile cuts `filename` at a NUL; the original keeps it
    shown = raw[:200]

    def bad(why: str) -> UnsafeZip:
        return UnsafeZip(f"zip member {shown!r}: {why}", file=shown)

    if not raw:
        raise bad("empty name")
    if len(raw) > MAX_NAME_CHARS:
        raise bad(f"name longer than {MAX_NAME_CHARS} characters")
    if "\x00" in raw:
        raise bad("NUL character in name")
    if _CONTROL.search(raw):
        raise bad("control character in name")
    if "\\" in raw:
        raise bad("backslash in name")
    if raw.startswith("/"):
        raise bad("absolute path")
    if _DRIVE.match(raw):
        raise bad("drive letter in name")
    parts = (raw[:-1] if raw.endswith("/") else raw).split("/")
    if ".." in parts:
        raise bad("'..' component (path traversal)")
    if any(p in ("", ".") for p in parts):
        raise bad("empty or '.' path component")


def _check_entry(info: zipfile.ZipInfo) -> None:
    name = info.filename
    mode = info.external_attr >> 16
    kind = stat.S_IFMT(mode)
    if kind == stat.S_IFLNK:
        raise UnsafeZip(f"zip member {name!r} is a symbolic link", file=name)
    if kind not in (0, stat.S_IFREG, stat.S_IFDIR):
        raise UnsafeZip(f"zip member {name!r} is not a regular file", file=name)
    if info.flag_bits & 0x1:
        raise UnsafeZip(f"zip member {name!r} is encrypted", file=name)
    if info.compress_type not in _SUPPORTED_METHODS:
        raise UnsafeZip(f"zip member {name!r} uses unsupported compression method "
                        f"{info.compress_type}", file=name)
    if info.compress_type == zipfile.ZIP_STORED and info.compress_size != info.file_size:
        raise UnsafeZip(f"zip member {name!r} is stored but declares different sizes",
                        file=name)


class SafeZip:
    """A validated archive: :meth:`names` of its files and capped :meth:`read`."""

    def __init__(self, zf: zipfile.ZipFile, members: dict[str, zipfile.ZipInfo],
                 max_total_bytes: int) -> None:
        self._zf = zf
        self._members = members
        self.max_total_bytes = max_total_bytes
        self.bytes_read = 0

    def names(self) -> list[str]:
        """File members in archive order (directories are left out)."""
        return list(self._members)

    def size_of(self, name: str) -> int:
        """The declared (uncompressed) size of ``name``."""
        return self._info(name).file_size

    def _info(self, name: str) -> zipfile.ZipInfo:
        try:
            return self._members[name]
        except KeyError:
            raise UnsafeZip(f"zip has no member {name[:200]!r}", file=name[:200]) from None

    def read(self, name: str) -> bytes:
        """Decompress ``name``, stopping at its declared size and the archive-wide byte cap."""
        info = self._info(name)
        declared = info.file_size
        out = bytearray()
        try:
            with self._zf.open(info) as member:
                while True:
                    want = min(_READ_CHUNK, declared + 1 - len(out))
                    chunk = member.read(want)
                    if not chunk:
                        break
                    self.bytes_read += len(chunk)
                    if self.bytes_read > self.max_total_bytes:
                        raise PayloadTooLarge(
                            f"zip members decompress to more than {self.max_total_bytes} "
                            f"bytes (stopped in {name!r})", file=name,
                            limit=self.max_total_bytes)
                    out += chunk
                    if len(out) > declared:
                        raise UnsafeZip(f"zip member {name!r} holds more data than the "
                                        f"{declared} bytes it declares", file=name)
        except (zipfile.BadZipFile, zlib.error, EOFError, OSError, NotImplementedError,
                RuntimeError, ValueError) as exc:
            raise UnsafeZip(f"zip member {name!r} is corrupt: {exc}", file=name) from None
        if len(out) != declared:
            raise UnsafeZip(f"zip member {name!r} holds {len(out)} bytes, not the {declared} "
                            f"it declares", file=name)
        return bytes(out)

    def close(self) -> None:
        fp = self._zf.fp
        self._zf.close()
        if fp is not None:
            fp.close()

    def __enter__(self) -> SafeZip:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __iter__(self) -> Iterator[str]:
        return iter(self._members)


def open_zip_safely(
    path: Path | str,
    *,
    max_members: int,
    max_total_bytes: int,
    max_ratio: float,
    ratio_min_bytes: int = 64 * 1024,
) -> SafeZip:
    """Validate the archive at ``path`` (see the module table) and open it for capped reads."""
    fp = open(path, "rb")  # owned by the SafeZip on success
    try:
        archive_size = fp.seek(0, 2)
        entries, cd_size = _end_record(fp)
        if entries > max_members:
            raise PayloadTooLarge(f"zip has {entries} entries, more than the limit of "
                                  f"{max_members}", limit=max_members)
        if cd_size > max(1, max_members) * CD_BYTES_PER_ENTRY:
            raise PayloadTooLarge(f"zip central directory of {cd_size} bytes is too large "
                                  f"for {max_members} entries", limit=max_members)
        fp.seek(0)
        try:
            zf = zipfile.ZipFile(fp)
        except (zipfile.BadZipFile, zipfile.LargeZipFile, EOFError, OSError, ValueError,
                struct.error, NotImplementedError, OverflowError) as exc:
            raise UnsafeZip(f"not a valid zip archive: {exc}") from None
        try:
            members = _validate(zf, archive_size, max_members=max_members,
                                max_total_bytes=max_total_bytes, max_ratio=max_ratio,
                                ratio_min_bytes=ratio_min_bytes)
        except BaseException:
            zf.close()
            raise
        return SafeZip(zf, members, max_total_bytes)
    except BaseException:
        fp.close()
        raise


def _validate(zf: zipfile.ZipFile, archive_size: int, *, max_members: int,
              max_total_bytes: int, max_ratio: float,
              ratio_min_bytes: int) -> dict[str, zipfile.ZipInfo]:
    infos = zf.infolist()
    if len(infos) > max_members:
        raise PayloadTooLarge(f"zip has {len(infos)} entries, more than the limit of "
                              f"{max_members}", limit=max_members)
    seen: set[str] = set()
    members: dict[str, zipfile.ZipInfo] = {}
    total_size = total_compressed = 0
    for info in infos:
        _check_name(info)
        name = info.filename
        if name in seen:
            raise UnsafeZip(f"zip member {name!r} appears more than once", file=name)
        seen.add(name)
        _check_entry(info)
        total_size += info.file_size
        total_compressed += info.compress_size
        if info.file_size > max_total_bytes or total_size > max_total_bytes:
            raise PayloadTooLarge(f"zip members declare more than {max_total_bytes} bytes "
                                  f"(at {name!r})", file=name, limit=max_total_bytes)
        if (info.file_size > ratio_min_bytes
                and info.file_size > max_ratio * max(info.compress_size, 1)):
            raise PayloadTooLarge(
                f"zip member {name!r} has compression ratio "
                f"{info.file_size / max(info.compress_size, 1):.0f}, over the limit of "
                f"{max_ratio:g}", file=name, limit=max_ratio)
        if not info.is_dir():
            members[name] = info
    if total_size > ratio_min_bytes and total_size > max_ratio * max(total_compressed, 1):
        raise PayloadTooLarge(
            f"zip has overall compression ratio {total_size / max(total_compressed, 1):.0f}, "
            f"over the limit of {max_ratio:g}", limit=max_ratio)
    _check_layout(infos, zf.start_dir, archive_size)
    return members


def _check_layout(infos: list[zipfile.ZipInfo], start_dir: int, archive_size: int) -> None:
    """Members' data must not overlap each other or the central directory.

    The end of each member is bounded below by its local header offset + the fixed
    header + its compressed size (its name, extra fields and data descriptor only add
    to that), so this never rejects a well-formed archive, while members sharing data
    (the "overlapping files" zip bomb) are caught.
    """
    ordered = sorted(infos, key=lambda i: i.header_offset)
    ends = [i.header_offset for i in ordered[1:]]
    bounds = [*ends, min(start_dir, archive_size)] if ordered else []
    for this, limit in zip(ordered, bounds, strict=True):
        end = this.header_offset + _LOCAL_HEADER + this.compress_size
        if this.header_offset < 0 or end > limit:
            name = this.filename
            raise UnsafeZip(f"zip member {name!r} overlaps another member or the central "
                            f"directory", file=name)
