"""Safe zip opening: real archives in tmp_path, some hand-patched to lie."""

import io
import os
import stat
import struct
import tracemalloc
import warnings
import zipfile
from pathlib import Path

import pytest

from api.errors import PayloadTooLarge, Problem
from api.uploads.zipimport import UnsafeZip, open_zip_safely

MiB = 1 << 20
LIMITS = {"max_members": 100, "max_total_bytes": 64 * MiB, "max_ratio": 100}


def make_zip(path: Path, members, *, method=zipfile.ZIP_DEFLATED) -> Path:
    """``members``: (name or ZipInfo, bytes) pairs, written as given (no name clean-up)."""
    with zipfile.ZipFile(path, "w", method) as zf:
        for name, data in members:
            info = name if isinstance(name, zipfile.ZipInfo) else zipfile.ZipInfo(name)
            zf.writestr(info, data, compress_type=method)
    return path


def patch(path: Path, old: bytes, new: bytes) -> None:
    """Replace every occurrence (local header and central directory) of ``old``."""
    data = path.read_bytes()
    assert old in data and len(old) == len(new)
    path.write_bytes(data.replace(old, new))


def cd_entries(data: bytes) -> list[int]:
    """Offsets of the central-directory file headers."""
    out, i = [], data.find(b"PK\x01\x02")
    while i >= 0:
        out.append(i)
        i = data.find(b"PK\x01\x02", i + 4)
    return out


def set_cd_field(path: Path, index: int, offset: int, fmt: str, value: int) -> None:
    data = bytearray(path.read_bytes())
    struct.pack_into(fmt, data, cd_entries(bytes(data))[index] + offset, value)
    path.write_bytes(bytes(data))


def as_zip64(path: Path, entries: int | None = None) -> None:
    """Rewrite the end records as zip64 ones (optionally claiming ``entries`` entries)."""
    data = path.read_bytes()
    eocd = data.rfind(b"PK\x05\x06")
    (_, _, _, _, n, cd_size, cd_offset, _) = struct.unpack_from("<4s4H2LH", data, eocd)
    n = n if entries is None else entries
    rec64 = struct.pack("<4sQ2H2L4Q", b"PK\x06\x06", 44, 45, 45, 0, 0, n, n, cd_size, cd_offset)
    loc = struct.pack("<4sLQL", b"PK\x06\x07", 0, eocd, 1)
    end = struct.pack("<4s4H2LH", b"PK\x05\x06", 0, 0, 0xFFFF, 0xFFFF, 0xFFFFFFFF, 0xFFFFFFFF, 0)
    path.write_bytes(data[:eocd] + rec64 + loc + end)


def unsafe(path: Path, **limits) -> Problem:
    with pytest.raises(Problem) as err:
        open_zip_safely(path, **{**LIMITS, **limits})
    return err.value


@pytest.fixture
def folder_zip(tmp_path) -> Path:
    return make_zip(tmp_path / "ok.zip", [
        (zipfile.ZipInfo("snap/"), b""),
        ("snap/labels.json", b'[{"file": "a.csv", "group": "p1", "events": []}]'),
        ("snap/a.csv", b"t,Fz\n" + b"0.0,1.5\n" * 5000),
        ("top.csv", os.urandom(1000)),
    ])


# -- happy path --------------------------------------------------------------------------


def test_a_folder_zip_opens_and_reads(folder_zip):
    with open_zip_safely(folder_zip, **LIMITS) as z:
        assert z.names() == ["snap/labels.json", "snap/a.csv", "top.csv"]  # no directories
        assert z.read("snap/a.csv") == b"t,Fz\n" + b"0.0,1.5\n" * 5000
        assert z.read("snap/labels.json").startswith(b"[{")
        assert len(z.read("top.csv")) == 1000 == z.size_of("top.csv")
        with pytest.raises(UnsafeZip) as err:
            z.read("missing.csv")
        assert err.value.extra["file"] == "missing.csv"


def test_stored_members_and_an_empty_archive(tmp_path):
    path = make_zip(tmp_path / "s.zip", [("a.csv", b"1,2\n")], method=zipfile.ZIP_STORED)
    with open_zip_safely(path, **LIMITS) as z:
        assert z.read("a.csv") == b"1,2\n"
    empty = make_zip(tmp_path / "e.zip", [])
    with open_zip_safely(empty, **LIMITS) as z:
        assert z.names() == []


def test_zip64_end_records_are_understood(folder_zip):
    as_zip64(folder_zip)
    with zipfile.ZipFile(folder_zip) as zf:  # still valid for zipfile itself
        assert len(zf.infolist()) == 4
    with open_zip_safely(folder_zip, **LIMITS) as z:
        assert z.read("top.csv") == z.read("top.csv")


def test_small_highly_compressible_files_are_not_bombs(tmp_path):
    path = make_zip(tmp_path / "z.zip", [("zeros.csv", b"0\n" * 20_000)])  # ratio ~ 400
    with open_zip_safely(path, **LIMITS) as z:
        assert len(z.read("zeros.csv")) == 40_000


# -- names ---------------------------------------------------------------------------------


@pytest.mark.parametrize(("name", "why"), [
    ("../evil.csv", ".."),
    ("snap/../../evil.csv", ".."),
    ("snap/..", ".."),
    ("/etc/passwd", "absolute"),
    ("C:/Windows/evil.csv", "drive"),
    ("c:evil.csv", "drive"),
    ("snap\\..\\evil.csv", "backslash"),
    ("snap//a.csv", "empty"),
    ("./a.csv", "'.'"),
    ("a\nb.csv", "control"),
    ("x" * 1025, "longer"),
])
def test_unsafe_names(tmp_path, name, why):
    path = make_zip(tmp_path / "n.zip", [("fine.csv", b"1"), (name, b"data")])
    err = unsafe(path)
    assert err.status == 422 and why in err.detail and err.extra["file"] == name[:200]


def test_a_nul_in_a_name(tmp_path):
    path = make_zip(tmp_path / "nul.zip", [("good.csv\x01../x", b"data")])
    patch(path, b"good.csv\x01../x", b"good.csv\x00../x")
    with zipfile.ZipFile(path) as zf:
        assert zf.namelist() == ["good.csv"]  # what zipfile alone would make of it
    err = unsafe(path)
    assert err.status == 422 and "NUL" in err.detail


def test_an_empty_name(tmp_path):
    path = make_zip(tmp_path / "e.zip", [("", b"data")])
    assert unsafe(path).status == 422


def test_duplicate_names(tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # zipfile warns "Duplicate name"
        path = make_zip(tmp_path / "d.zip", [("a.csv", b"1"), ("b.csv", b"2"), ("a.csv", b"3")])
    err = unsafe(path)
    assert err.status == 422 and "more than once" in err.detail and err.extra["file"] == "a.csv"


# -- entry types ---------------------------------------------------------------------------


def unix_member(name: str, mode: int) -> zipfile.ZipInfo:
    info = zipfile.ZipInfo(name)
    info.create_system = 3
    info.external_attr = mode << 16
    return info


def test_a_symlink_member(tmp_path):
    path = make_zip(tmp_path / "l.zip", [
        ("a.csv", b"1"), (unix_member("labels.json", stat.S_IFLNK | 0o777), b"/etc/passwd")])
    err = unsafe(path)
    assert err.status == 422 and "symbolic link" in err.detail
    assert err.extra["file"] == "labels.json"


def test_a_fifo_member(tmp_path):
    path = make_zip(tmp_path / "f.zip", [(unix_member("p", stat.S_IFIFO | 0o644), b"")])
    assert "not a regular file" in unsafe(path).detail


def test_regular_unix_modes_are_fine(tmp_path):
    path = make_zip(tmp_path / "m.zip", [(unix_member("a.csv", stat.S_IFREG | 0o644), b"1"),
                                         (unix_member("d/", stat.S_IFDIR | 0o755), b"")])
    with open_zip_safely(path, **LIMITS) as z:
        assert z.names() == ["a.csv"]


def test_an_encrypted_member(tmp_path):
    path = make_zip(tmp_path / "c.zip", [("a.csv", b"1,2\n")])
    set_cd_field(path, 0, 8, "<H", 0x1)  # general purpose flag: encrypted
    err = unsafe(path)
    assert err.status == 422 and "encrypted" in err.detail


def test_an_unsupported_compression_method(tmp_path):
    path = make_zip(tmp_path / "c.zip", [("a.csv", b"1,2\n")])
    set_cd_field(path, 0, 10, "<H", 99)  # AE-x / unknown
    assert "compression method" in unsafe(path).detail


# -- counts, sizes, ratios -----------------------------------------------------------------


def test_too_many_members(tmp_path):
    path = make_zip(tmp_path / "m.zip", [(f"r{i}.csv", b"1") for i in range(101)])
    err = unsafe(path)
    assert err.status == 413 and "101 entries" in err.detail
    with open_zip_safely(path, **{**LIMITS, "max_members": 101}) as z:
        assert len(z.names()) == 101


def test_too_many_members_claimed_by_zip64_records(folder_zip):
    as_zip64(folder_zip, entries=10**12)
    err = unsafe(folder_zip)
    assert err.status == 413 and "entries" in err.detail


def test_a_central_directory_larger_than_its_entry_count_allows(tmp_path):
    path = make_zip(tmp_path / "m.zip", [(f"r{i:05d}.csv", b"") for i in range(2000)])
    data = bytearray(path.read_bytes())
    eocd = data.rfind(b"PK\x05\x06")
    struct.pack_into("<2H", data, eocd + 8, 1, 1)  # the end record claims a single entry
    path.write_bytes(bytes(data))
    err = unsafe(path, max_members=10)
    assert err.status == 413 and "central directory" in err.detail


def write_zeros(path: Path, name: str, size: int) -> Path:
    """A deflated member of ``size`` zero bytes, written in chunks (never all in memory)."""
    info = zipfile.ZipInfo(name)
    info.compress_type = zipfile.ZIP_DEFLATED
    with zipfile.ZipFile(path, "w") as zf, zf.open(info, "w") as out:
        block = bytes(MiB)
        for _ in range(size // MiB):
            out.write(block)
    return path


def test_a_classic_high_ratio_bomb(tmp_path):
    path = write_zeros(tmp_path / "bomb.zip", "bomb.csv", 256 * MiB)
    assert path.stat().st_size < MiB  # ~1000:1
    tracemalloc.start()
    err = unsafe(path, max_total_bytes=1 << 40)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert err.status == 413 and "compression ratio" in err.detail
    assert err.extra["file"] == "bomb.csv"
    assert peak < MiB


def test_a_declared_size_over_the_total(tmp_path):
    path = write_zeros(tmp_path / "big.zip", "big.csv", 8 * MiB)
    err = unsafe(path, max_total_bytes=4 * MiB, max_ratio=10**6)
    assert err.status == 413 and "declare more than" in err.detail


def test_many_small_members_with_a_high_overall_ratio(tmp_path):
    members = [(f"z{i}.csv", bytes(60_000)) for i in range(50)]  # each below ratio_min_bytes
    path = make_zip(tmp_path / "many.zip", members)
    err = unsafe(path)
    assert err.status == 413 and "overall compression ratio" in err.detail


def test_a_member_whose_header_understates_its_size(tmp_path):
    """Declares 1000 bytes (ratio ~1 — passes every declared check); inflates to 64 MiB."""
    path = write_zeros(tmp_path / "liar.zip", "liar.csv", 64 * MiB)
    for where in ("local", "cd"):
        data = bytearray(path.read_bytes())
        off = data.find(b"PK\x03\x04") + 22 if where == "local" else cd_entries(bytes(data))[0] + 24
        struct.pack_into("<L", data, off, 1000)
        path.write_bytes(bytes(data))
    with open_zip_safely(path, **LIMITS) as z:
        assert z.size_of("liar.csv") == 1000
        tracemalloc.start()
        with pytest.raises(Problem) as err:
            z.read("liar.csv")
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        assert err.value.status == 422 and err.value.extra["file"] == "liar.csv"
        assert z.bytes_read <= 1001 and peak < 4 * MiB


def test_a_member_whose_header_overstates_its_size(tmp_path):
    path = make_zip(tmp_path / "short.zip", [("short.csv", os.urandom(100_000))])
    size = 100_000
    set_cd_field(path, 0, 24, "<L", size + 50_000)  # ratio 1.5: passes the declared checks
    with open_zip_safely(path, **LIMITS) as z, pytest.raises(UnsafeZip) as err:
        z.read("short.csv")
    assert "not the 150000 it declares" in err.value.detail


def test_a_stored_member_with_inconsistent_sizes(tmp_path):
    path = make_zip(tmp_path / "s.zip", [("a.csv", b"x" * 100)], method=zipfile.ZIP_STORED)
    set_cd_field(path, 0, 24, "<L", 10**6)
    assert "stored but declares different sizes" in unsafe(path).detail


def test_overlapping_members(tmp_path):
    """The Fifield-style bomb: many central-directory entries sharing one local file."""
    path = make_zip(tmp_path / "o.zip", [("a.csv", b"1,2\n" * 100), ("b.csv", b"1,2\n" * 100)])
    set_cd_field(path, 1, 42, "<L", 0)  # b.csv's local header offset := a.csv's
    err = unsafe(path)
    assert err.status == 422 and "overlaps" in err.detail


def test_the_running_cap_counts_every_read(tmp_path):
    path = make_zip(tmp_path / "r.zip", [("a.csv", os.urandom(1000))])
    with open_zip_safely(path, **{**LIMITS, "max_total_bytes": 1500}) as z:
        z.read("a.csv")
        with pytest.raises(PayloadTooLarge):
            z.read("a.csv")


# -- not zips ------------------------------------------------------------------------------


@pytest.mark.parametrize("content", [b"", b"not a zip at all", os.urandom(5000),
                                     b"PK\x05\x06" + b"\0" * 10])
def test_garbage_is_refused(tmp_path, content):
    path = tmp_path / "g.zip"
    path.write_bytes(content)
    assert unsafe(path).status == 422


def test_a_truncated_zip(folder_zip):
    folder_zip.write_bytes(folder_zip.read_bytes()[:-30])
    assert unsafe(folder_zip).status == 422


def test_a_corrupt_member_stream(tmp_path):
    path = make_zip(tmp_path / "c.zip", [("a.csv", os.urandom(10_000))],
                    method=zipfile.ZIP_STORED)
    data = bytearray(path.read_bytes())
    data[100] ^= 0xFF  # inside the stored data: the CRC no longer matches
    path.write_bytes(bytes(data))
    with open_zip_safely(path, **LIMITS) as z, pytest.raises(UnsafeZip) as err:
        z.read("a.csv")
    assert "corrupt" in err.value.detail


def test_the_file_is_closed_after_a_refusal(tmp_path):
    path = make_zip(tmp_path / "x.zip", [("../x", b"1")])
    before = len(os.listdir("/proc/self/fd"))
    for _ in range(20):
        unsafe(path)
    assert len(os.listdir("/proc/self/fd")) <= before


def test_a_str_path_is_accepted(tmp_path):
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        zf.writestr("a.csv", b"1")
    path = tmp_path / "p.zip"
    path.write_bytes(buf.getvalue())
    with open_zip_safely(str(path), **LIMITS) as z:
        assert z.read("a.csv") == b"1"
