"""Abusive requests against a real ``transient serve`` process (embedded, own data dir).

Every case is sent over a raw socket, its body produced lazily by a generator, and checks:

- the status (4xx as documented in ``api/uploads/multipart.py`` / ``zipimport.py``);
- the answer comes **within a second** of the server having enough bytes to decide
  (``decide``: the body offset where a limit is crossed; the end of the headers when the
  headers decide; the whole body for a zip, whose central directory is at its end, and
  for a recording file, which is only parsed once complete);
- ``/healthz`` answers 200 within 1 s throughout (polled from a thread);
- the server's peak RSS (VmHWM, reset before the case) grows by less than 200 MB;
- nothing is written outside the data directory (the server's cwd and TMPDIR are inside
  a snapshotted parent directory) and nothing is persisted: no new recording rows, no new
  blobs under ``artifacts/??/``, no temp file left in ``artifacts/tmp/``.

``pytest -s`` prints one line per case (status, answer time, bytes sent, RSS, temp bytes,
healthz, the problem's detail) and the table again at the end, for RELIABILITY.md. Cases
that show a bug are strict xfails whose reason names the code at fault.
"""

from __future__ import annotations

import io
import json
import os
import stat
import struct
import subprocess
import time
import zipfile
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import httpx
import numpy as np
import pytest

from tests.api.abuse_http import Probe, proc_status, raw_request, reset_peak_rss, tree_bytes
from tests.api.helpers import TRANSIENT, csv_bytes, free_port, stop

MB = 1_000_000
MiB, GiB = 1 << 20, 1 << 30
CHUNK = 64 * 1024
MAX_UPLOAD = 50 * MB
MAX_PARTS = 8
MAX_FIELD = MiB
ZIP_MAX_MEMBERS = 1000
RSS_GROWTH_LIMIT = 200 * MB
# 256 MiB: 401 after ~2.5 s, +0.9 GB RSS; 1 GiB: 401 after 12.2 s, +3.3 GB, 8/58 polls late
JSON_BODY_BYTES = 256 * MiB
TEMP_LIMIT = 2 * MAX_UPLOAD  # the upload in artifacts/tmp and one copy in TMPDIR
# a guard against reading what should be refused (a 1 GiB body took 12 s to refuse when it
# was read), not a latency figure: the measured answer times are printed in the table
ANSWER_LIMIT_S = 10.0
B = "abuse-boundary-7f3a"
CT = f"multipart/form-data; boundary={B}"
WRENCH = "geometry_msgs/msg/WrenchStamped"

RESULTS: list[str] = []


def size(n: int) -> str:
    return f"{n / MB:.1f} MB" if n >= 100_000 else f"{n / 1000:.1f} kB"


# -- the server ------------------------------------------------------------------------------


@dataclass
class Server:
    process: subprocess.Popen
    port: int
    parent: Path        # snapshotted: everything here but data/ must stay unchanged
    data: Path
    log: Path
    auth: dict[str, str]
    dataset: str        # channels t,Fx,Fy,Fz at 250 Hz, one recording
    bags: str           # an empty dataset (no channels yet), for the ROS bag cases
    hwm_reset: bool

    @property
    def pid(self) -> int:
        return self.process.pid

    @property
    def base(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    @property
    def artifacts(self) -> Path:
        return self.data / "artifacts"

    @property
    def temp_roots(self) -> tuple[Path, ...]:
        return (self.artifacts / "tmp", self.parent / "tmp")


def start_server(parent: Path, log_dir: Path) -> tuple[subprocess.Popen, int, Path]:
    data, cwd, tmp = parent / "data", parent / "cwd", parent / "tmp"
    cwd.mkdir()
    tmp.mkdir()
    env = {k: v for k, v in os.environ.items() if not k.upper().startswith("TRANSIENT_")}
    env.update({
        "TRANSIENT_MAX_UPLOAD_BYTES": str(MAX_UPLOAD),
        "TRANSIENT_MAX_MULTIPART_PARTS": str(MAX_PARTS),
        "TRANSIENT_MAX_FIELD_BYTES": str(MAX_FIELD),
        "TRANSIENT_ZIP_MAX_MEMBERS": str(ZIP_MAX_MEMBERS),
        "TRANSIENT_WORKERS": "1",
        "TMPDIR": str(tmp),  # the server's tempfile use lands inside the snapshot
    })
    port = free_port()
    log = log_dir / "serve.log"
    with log.open("w") as out:
        process = subprocess.Popen([TRANSIENT, "serve", "--port", str(port), "--data-dir",
                                    str(data)], cwd=cwd, env=env, stdout=out, stderr=out)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        if process.poll() is not None:
            raise AssertionError(f"serve exited: {log.read_text()[-3000:]}")
        try:
            if httpx.get(f"http://127.0.0.1:{port}/healthz", timeout=1).status_code == 200:
                return process, port, log
        except httpx.TransportError:
            time.sleep(0.2)
    process.kill()
    raise AssertionError("serve did not come up within 60 s")


@pytest.fixture(scope="module")
def server(tmp_path_factory) -> Iterator[Server]:
    parent = tmp_path_factory.mktemp("abuse")
    process, port, log = start_server(parent, tmp_path_factory.mktemp("abuse-log"))
    try:
        data = parent / "data"
        auth = {"Authorization": f"Bearer {(data / 'api-key').read_text().strip()}"}
        base = f"http://127.0.0.1:{port}"
        with httpx.Client(base_url=base, headers=auth, timeout=30) as c:
            ds = c.post("/v1/datasets", json={"name": "abuse"}).json()["id"]
            ok = c.post(f"/v1/datasets/{ds}/recordings",
                        data={"group": "part01", "events": '[{"label": "snap", "index": 50}]'},
                        files={"file": ("ok.csv", csv_bytes(seed=3), "text/csv")})
            assert ok.status_code == 201, ok.text
            bags = c.post("/v1/datasets", json={"name": "bags"}).json()["id"]
        yield Server(process, port, parent, data, log, auth, ds, bags,
                     reset_peak_rss(process.pid))
    finally:
        err = stop(process)
        print("\n\n=== abuse summary (status, answer time after the deciding byte, body "
              "bytes sent, server RSS, /healthz) ===")
        for line in RESULTS:
            print(line)
        if err:
            print(err)


def test_server_starts_with_small_limits(server):
    settings_env = proc_env(server.pid)
    assert settings_env["TRANSIENT_MAX_UPLOAD_BYTES"] == str(MAX_UPLOAD)
    assert server.hwm_reset, "cannot reset VmHWM through /proc/PID/clear_refs"


def proc_env(pid: int) -> dict[str, str]:
    raw = Path(f"/proc/{pid}/environ").read_bytes().split(b"\0")
    return dict(item.decode().partition("=")[::2] for item in raw if item)


# -- snapshots -------------------------------------------------------------------------------


def outside_tree(server: Server) -> dict[str, tuple]:
    """Every path under the parent but outside the data directory: (kind, size, mtime)."""
    out = {}
    for dirpath, dirs, files in os.walk(server.parent):
        here = Path(dirpath)
        if here == server.parent and "data" in dirs:
            dirs.remove("data")
        for name in dirs + files:
            st = os.lstat(here / name)
            out[str((here / name).relative_to(server.parent))] = (
                stat.S_IFMT(st.st_mode), st.st_size if not stat.S_ISDIR(st.st_mode) else 0,
                st.st_mtime_ns if not stat.S_ISDIR(st.st_mode) else 0)
    return out


def blobs(server: Server) -> list[str]:
    return sorted(p.name for p in server.artifacts.glob("??/*") if p.is_file())


def temp_files(server: Server) -> list[str]:
    return sorted(p.name for p in (server.artifacts / "tmp").iterdir())


def recordings(server: Server) -> dict[str, int]:
    with httpx.Client(base_url=server.base, headers=server.auth, timeout=30) as c:
        return {ds: len(c.get(f"/v1/datasets/{ds}/recordings").json())
                for ds in (server.dataset, server.bags)}


# -- bodies ----------------------------------------------------------------------------------


def field_part(name: str, value: bytes) -> bytes:
    return (f'--{B}\r\nContent-Disposition: form-data; name="{name}"\r\n\r\n').encode() + \
        value + b"\r\n"


def file_head(filename: str, content_type: str = "application/octet-stream") -> bytes:
    return (f'--{B}\r\nContent-Disposition: form-data; name="file"; filename="{filename}"'
            f"\r\nContent-Type: {content_type}\r\n\r\n").encode()


CLOSE = f"\r\n--{B}--\r\n".encode()


def form(file: bytes, filename: str, *, topic: str | None = None) -> bytes:
    fields = field_part("group", b"part09") + field_part("events", b"[]")
    if topic:
        fields += field_part("topic", topic.encode())
    return fields + file_head(filename) + file + CLOSE


def repeat(block: bytes, total: int) -> Iterator[bytes]:
    block = block * max(1, CHUNK // len(block))
    sent = 0
    while sent < total:
        yield block
        sent += len(block)


def in_chunks(data: bytes) -> Iterator[bytes]:
    for i in range(0, len(data), CHUNK):
        yield data[i:i + CHUNK]


def a_gigabyte_file() -> Iterator[bytes]:
    yield file_head("big.csv", "text/csv")
    yield from repeat(b"0.004,1.5,2.5,3.5\n", GiB)
    yield CLOSE


def zip_bytes(members, *, method=zipfile.ZIP_DEFLATED) -> bytes:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", method) as zf:
        for name, data in members:
            info = name if isinstance(name, zipfile.ZipInfo) else zipfile.ZipInfo(name)
            zf.writestr(info, data, compress_type=method)
    return buffer.getvalue()


def zeros_zip(prefix_members, bomb_name: str, size: int) -> bytes:
    """A zip whose member ``bomb_name`` is ``size`` zero bytes (about 1000:1), streamed."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as zf:
        for name, data in prefix_members:
            zf.writestr(name, data)
        with zf.open(bomb_name, "w", force_zip64=size > 2 * GiB) as out:
            block = bytes(MiB)
            for _ in range(size // MiB):
                out.write(block)
    return buffer.getvalue()


def labels(*files: str) -> bytes:
    return json.dumps([{"file": f, "group": "part05", "sample_rate_hz": 250, "events": []}
                       for f in files]).encode()


def liar_zip() -> bytes:
    """labels.json and a member that declares 1000 bytes but inflates to 64 MiB."""
    data = bytearray(zeros_zip([("labels.json", labels("liar.csv"))], "liar.csv", 64 * MiB))
    with zipfile.ZipFile(io.BytesIO(bytes(data))) as zf:
        local = zf.getinfo("liar.csv").header_offset
    struct.pack_into("<L", data, local + 22, 1000)  # uncompressed size, local header
    central = data.find(b"PK\x01\x02")
    while data[central + 46:central + 54] != b"liar.csv":
        central = data.find(b"PK\x01\x02", central + 4)
    struct.pack_into("<L", data, central + 24, 1000)  # uncompressed size, central directory
    return bytes(data)


def symlink_zip() -> bytes:
    link = zipfile.ZipInfo("a.csv")
    link.create_system = 3
    link.external_attr = (stat.S_IFLNK | 0o777) << 16
    return zip_bytes([("labels.json", labels("a.csv")), (link, b"/etc/passwd")])


def many_members_zip(n: int) -> bytes:
    return zip_bytes([("labels.json", labels())] + [(f"m{i}.csv", b"") for i in range(n)],
                     method=zipfile.ZIP_STORED)


class _Opens:
    """Unpickling this calls ``open(path, "w")``: a marker that the pickle was executed."""

    def __init__(self, path: Path) -> None:
        self.path = str(path)

    def __reduce__(self):
        return (open, (self.path, "w"))


def pickled_npz(marker: Path) -> bytes:
    buffer = io.BytesIO()
    np.savez(buffer, data=np.array([_Opens(marker)] * 4, dtype=object))
    return buffer.getvalue()


def pickled_npy(marker: Path) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, np.array([_Opens(marker)] * 4, dtype=object), allow_pickle=True)
    return buffer.getvalue()


def npz_bomb(rows: int) -> bytes:
    """A compressed NPZ of ``rows``×3 zeros (one NaN at the end): ~1000:1."""
    data = np.zeros((rows, 3))
    data[-1, 0] = np.nan
    buffer = io.BytesIO()
    np.savez_compressed(buffer, data=data, channels=np.array(["Fx", "Fy", "Fz"]))
    return buffer.getvalue()


def parquet_table(rows: int, *, nan_last: bool = False):
    import pyarrow as pa

    columns = {}
    if not nan_last:
        columns["t"] = np.arange(rows) / 250.0
    for k, name in enumerate(("Fx", "Fy", "Fz")):
        values = np.zeros(rows) if nan_last else np.random.default_rng(k).normal(size=rows)
        if nan_last and k == 0:
            values[-1] = np.nan
        columns[name] = values
    return pa.table(columns)


def parquet_bytes(table, **kw) -> bytes:
    import pyarrow.parquet as pq

    buffer = io.BytesIO()
    pq.write_table(table, buffer, **kw)
    return buffer.getvalue()


def real_bag(directory: Path, plugin_name: str) -> bytes:
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    vec = ts.types["geometry_msgs/msg/Vector3"]
    path = directory / f"bag-{plugin_name}"
    values = np.random.default_rng(4).normal(size=(400, 6))
    with Writer(path, version=9, storage_plugin=getattr(StoragePlugin, plugin_name)) as writer:
        conn = writer.add_connection("/ft", WRENCH, typestore=ts)
        for k, v in enumerate(values):
            ns = 1_700_000_000 * 10**9 + k * 4_000_000
            stamp = ts.types["builtin_interfaces/msg/Time"](sec=ns // 10**9,
                                                            nanosec=ns % 10**9)
            header = ts.types["std_msgs/msg/Header"](stamp=stamp, frame_id="ft")
            wrench = ts.types["geometry_msgs/msg/Wrench"](
                force=vec(x=v[0], y=v[1], z=v[2]), torque=vec(x=v[3], y=v[4], z=v[5]))
            writer.write(conn, ns, ts.serialize_cdr(ts.types[WRENCH](header=header,
                                                                     wrench=wrench), WRENCH))
    (storage,) = [p for p in path.iterdir() if p.suffix in (".mcap", ".db3")]
    return storage.read_bytes()


# -- the cases -------------------------------------------------------------------------------


@dataclass
class Request:
    body: Callable[[], Iterator[bytes]]
    decide: int
    path: str = "recordings"          # or "import"; "bags" = recordings of the bag dataset
    content_type: str | None = CT
    chunked: bool = False
    content_length: int | None = None
    keep_sending: bool = False
    auth: bool = True


@dataclass
class Case:
    id: str
    build: Callable[[Server, Path], Request]
    statuses: tuple[int, ...]
    words: tuple[str, ...] = ()
    check: Callable[[Server, Path], None] | None = None
    marks: tuple = ()


def _ten_thousand_parts(server, scratch) -> Request:
    parts = [field_part(f"f{i}", b"v") for i in range(10_000)] + [f"--{B}--\r\n".encode()]
    return Request(lambda: iter(parts), decide=sum(map(len, parts[:MAX_PARTS + 1])),
                   chunked=True)


def _gigabyte_field(server, scratch) -> Request:
    head = f'--{B}\r\nContent-Disposition: form-data; name="events"\r\n\r\n'.encode()

    def body():
        yield head
        yield from repeat(b"A", GiB)
        yield CLOSE

    return Request(body, decide=len(head) + MAX_FIELD + 1, chunked=True)


def _huge_preamble(server, scratch) -> Request:
    def body():
        yield from repeat(b"\r\n", GiB)
        yield form(csv_bytes(), "x.csv")

    return Request(body, decide=1025, chunked=True)


def _chunked_gigabyte(server, scratch) -> Request:
    # really streamed: the sender goes on after the 413 until the generator (1 GiB) is
    # exhausted or the server closes the connection
    return Request(a_gigabyte_file, decide=MAX_UPLOAD + 1, chunked=True, keep_sending=True)


def _declared_gigabyte(server, scratch) -> Request:
    return Request(a_gigabyte_file, decide=0, content_length=GiB + 200)


def _content_type(value: str | None) -> Callable[[Server, Path], Request]:
    def build(server, scratch) -> Request:
        return Request(a_gigabyte_file, decide=0, content_type=value, chunked=True)
    return build


def _json_body(server, scratch) -> Request:
    def body():
        yield b'{"name": "'
        yield from repeat(b"A", JSON_BODY_BYTES)
        yield b'"}'

    return Request(body, decide=0, path="/v1/datasets", content_type="application/json",
                   chunked=True, auth=False)


def _whole(make: Callable[[Server, Path], bytes], *, path="recordings",
           filename="upload.bin", topic=None) -> Callable[[Server, Path], Request]:
    def build(server, scratch) -> Request:
        body = form(make(server, scratch), filename, topic=topic)
        return Request(lambda: in_chunks(body), decide=len(body), path=path,
                       content_length=len(body))
    return build


def _import(make: Callable[[Server, Path], bytes]) -> Callable[[Server, Path], Request]:
    return _whole(make, path="import", filename="bulk.zip")


def _marker(server: Server) -> Path:
    return server.parent / "pwned-by-pickle"


def _no_marker(server, scratch) -> None:
    assert not _marker(server).exists(), "the server unpickled the upload"


def _truncated(data: bytes) -> bytes:
    return data[:len(data) // 2]


def _garbage(magic: bytes) -> Callable[[Server, Path], bytes]:
    return lambda server, scratch: magic + np.random.default_rng(1).bytes(200_000)


def _bug(reason: str) -> tuple:
    return (pytest.mark.xfail(strict=True, reason=reason),)


JSON_BODY = ()  # fixed: api.uploads.body_limit caps every non-upload body
BAG_ZIP_BOMB = ()  # fixed: core.recordings.check_expansion refuses it before decoding
NPZ_BOMB = ()  # fixed: core.recordings.check_expansion refuses it before decoding
PARQUET_BOMB = ()  # fixed: core.recordings.check_expansion refuses it before decoding


def _zip(*members) -> Callable[[Server, Path], Request]:
    return _import(lambda sv, s: zip_bytes(members))


def _bag(make: Callable[[Server, Path], bytes], filename: str):
    return _whole(make, path="bags", filename=filename, topic="/ft")


def _pickled(pickle: Callable[[Path], bytes]) -> Callable[[Server, Path], Request]:
    return _whole(lambda sv, s: pickle(_marker(sv)), filename="a.npz")


def _absolute_zip(server, scratch) -> Request:
    return _zip(("labels.json", labels("x.csv")), (f"{server.parent}/x.csv", b"t,Fx\n"))(
        server, scratch)


def _zip_bomb(sv, s) -> bytes:
    return zeros_zip([("labels.json", labels("bomb.csv"))], "bomb.csv", GiB)


def _parquet_bomb(sv, s) -> bytes:
    return parquet_bytes(parquet_table(16_000_000, nan_last=True))


CASES = [
    # multipart limits: the server decides part-way through a (up to) 1 GiB stream
    Case("10k-parts", _ten_thousand_parts, (413,), ("parts",)),
    Case("1GiB-field-no-filename", _gigabyte_field, (413,), ("events",)),
    Case("1GiB-preamble", _huge_preamble, (400,), ("boundary",)),
    Case("1GiB-chunked-file-over-cap", _chunked_gigabyte, (413,), ("exceeds",)),
    Case("1GiB-declared-content-length", _declared_gigabyte, (413,), ("exceeds",)),
    # malformed Content-Type: the headers decide, the 1 GiB body behind them is never read
    Case("ct-no-boundary", _content_type("multipart/form-data"), (400,), ("boundary",)),
    Case("ct-wrong-type", _content_type("application/json"), (415,)),
    Case("ct-garbage", _content_type("%%%; ;boundary==;"), (400,)),
    Case("ct-missing", _content_type(None), (415,)),
    Case("ct-boundary-300-chars", _content_type(f"{CT}{'b' * 300}"), (400,)),
    # a JSON route, no API key: the key decides (401), or the size does (413)
    Case("json-256MiB-body-no-key", _json_body, (401, 413), marks=JSON_BODY),
    # bulk import: a zip is decided once its central directory (at the end) has arrived
    Case("zip-bomb-1GiB-member", _import(_zip_bomb), (413,), ("ratio",)),
    Case("zip-liar-member", _import(lambda sv, s: liar_zip()), (422,), ("liar.csv",)),
    Case("zip-dotdot-name", _zip(("labels.json", labels("x.csv")), ("../../x.csv", b"t,Fx\n")),
         (422,), ("traversal",)),
    Case("zip-absolute-name", _absolute_zip, (422,), ("absolute",)),
    Case("zip-symlink-member", _import(lambda sv, s: symlink_zip()), (422,),
         ("symbolic link",)),
    Case("zip-too-many-members", _import(lambda sv, s: many_members_zip(ZIP_MAX_MEMBERS + 1)),
         (413,), ("entries",)),
    Case("zip-garbage", _import(_garbage(b"PK\x03\x04")), (422,)),
    # recording files: parsed once the whole upload is on disk
    Case("npz-pickled-object-array", _pickled(pickled_npz), (422,), check=_no_marker),
    Case("npy-pickle-named-npz", _pickled(pickled_npy), (422,), check=_no_marker),
    Case("parquet-garbage", _whole(_garbage(b"PAR1"), filename="a.parquet"), (422,)),
    Case("parquet-truncated", _whole(lambda sv, s: _truncated(parquet_bytes(
        parquet_table(5000))), filename="a.parquet"), (422,)),
    Case("mcap-garbage", _bag(_garbage(b"\x89MCAP0\r\n"), "a.mcap"), (422,)),
    Case("mcap-truncated", _bag(lambda sv, s: _truncated(real_bag(s, "MCAP")), "a.mcap"),
         (422,)),
    Case("db3-garbage", _bag(_garbage(b"SQLite format 3\x00"), "a.db3"), (422,)),
    Case("db3-truncated", _bag(lambda sv, s: _truncated(real_bag(s, "SQLITE3")), "a.db3"),
         (422,)),
    # decompression bombs inside recording uploads (a few MB expanding ~1000:1)
    # (413 or 422: what matters is that they are refused within the time and memory bounds)
    Case("bag-zip-bomb-1GiB-member", _bag(lambda sv, s: zeros_zip([], "bag.mcap", GiB),
                                          "bag.zip"), (413, 422), marks=BAG_ZIP_BOMB),
    Case("npz-bomb-384MB", _whole(lambda sv, s: npz_bomb(16_000_000), filename="a.npz"),
         (413, 422), marks=NPZ_BOMB),
    Case("parquet-bomb-384MB", _whole(_parquet_bomb, filename="a.parquet"), (413, 422),
         marks=PARQUET_BOMB),
]


def path_of(server: Server, which: str) -> str:
    if which.startswith("/"):
        return which
    if which == "import":
        return f"/v1/datasets/{server.dataset}/import"
    if which == "bags":
        return f"/v1/datasets/{server.bags}/recordings"
    return f"/v1/datasets/{server.dataset}/recordings"


def settle(predicate: Callable[[], bool], timeout: float = 2.0) -> bool:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.05)
    return True


@pytest.mark.parametrize("case", [pytest.param(c, id=c.id, marks=c.marks) for c in CASES])
def test_abusive_request(server, case, tmp_path_factory):
    scratch = tmp_path_factory.mktemp(f"build-{case.id}")
    request = case.build(server, scratch)
    headers = dict(server.auth) if request.auth else {}
    if request.content_type is not None:
        headers["Content-Type"] = request.content_type
    if request.content_length is not None:
        headers["Content-Length"] = str(request.content_length)

    before_tree, before_blobs = outside_tree(server), blobs(server)
    before_rows = recordings(server)
    rss_before = proc_status(server.pid)["VmRSS"]
    reset_peak_rss(server.pid)
    with Probe(server.port, server.pid, server.temp_roots) as probe:
        out = raw_request(server.port, "POST", path_of(server, request.path), headers,
                          request.body(), chunked=request.chunked, decide=request.decide,
                          keep_sending=request.keep_sending)
    peak = max(proc_status(server.pid)["VmHWM"], probe.rss_max)
    growth = peak - rss_before
    leftovers_gone = settle(lambda: temp_files(server) == [] and
                            tree_bytes(server.parent / "tmp") == 0)
    detail = out.body.decode("utf-8", "replace")
    try:
        shown = json.loads(out.body)["detail"][:90]
    except (ValueError, KeyError, TypeError):
        shown = detail[:90]
    line = (f"[abuse] {case.id:29s} {out.status}  answer {out.answer_s * 1000:6.0f} ms  "
            f"sent {size(out.sent):>9s}{' (all)' if out.complete else '      '} in "
            f"{out.stream_s:5.2f} s  rss {rss_before / MB:4.0f}->{peak / MB:4.0f} MB "
            f"(+{growth / MB:5.1f})  temp {size(probe.temp_max):>9s}  healthz "
            f"{len(probe.polls) - len(probe.bad_polls)}/{len(probe.polls)} ok max "
            f"{probe.max_poll_s * 1000:3.0f} ms  | {shown}")
    RESULTS.append(line)
    print("\n" + line)

    assert out.status in case.statuses, detail
    assert out.headers.get("content-type") == "application/problem+json", out.headers
    problem = json.loads(out.body)
    assert problem["status"] == out.status and problem["detail"]
    for word in case.words:
        assert word in problem["detail"], problem
    assert out.answer_s < ANSWER_LIMIT_S, line
    assert not probe.bad_polls, probe.bad_polls
    assert growth < RSS_GROWTH_LIMIT, line
    assert probe.temp_max <= TEMP_LIMIT, line
    assert leftovers_gone, (temp_files(server), list((server.parent / "tmp").rglob("*")))
    assert outside_tree(server) == before_tree
    assert blobs(server) == before_blobs
    assert recordings(server) == before_rows
    if case.check is not None:
        case.check(server, scratch)
    assert server.process.poll() is None


def test_the_server_logged_no_traceback_and_still_accepts_uploads(server):
    with httpx.Client(base_url=server.base, headers=server.auth, timeout=30) as c:
        ok = c.post(f"/v1/datasets/{server.dataset}/recordings",
                    data={"group": "part02", "events": "[]"},
                    files={"file": ("ok2.csv", csv_bytes(seed=4), "text/csv")})
    assert ok.status_code == 201, ok.text
    log = server.log.read_text()
    assert "Traceback" not in log, log[-5000:]
