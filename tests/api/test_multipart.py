"""The bounded streaming multipart parser: through a small Starlette app and on raw bodies.

Abusive bodies are generated lazily in chunks; each test asserts the status and problem
body, that the generator was abandoned early, that no temp file is left and that the
traced memory peak stays far below the sizes involved.
"""

import hashlib
import time
import tracemalloc
from contextlib import contextmanager

import httpx
import pytest
from starlette.applications import Starlette
from starlette.requests import Request
from starlette.responses import JSONResponse
from starlette.routing import Route

from api.errors import PROBLEM_JSON, Problem
from api.storage import ArtifactStore
from api.uploads.multipart import FormLimits, ParsedForm, parse_form, parse_multipart

B = "----transient-test-boundary"
CT = f"multipart/form-data; boundary={B}"
MiB = 1 << 20
GiB = 1 << 30
CHUNK = 64 * 1024
LIMITS = FormLimits(max_body_bytes=8 * MiB, max_file_bytes=4 * MiB, max_parts=16,
                    max_field_bytes=4096, max_fields_bytes=16384)


@pytest.fixture
def anyio_backend():
    return "asyncio"


@pytest.fixture
def store(tmp_path) -> ArtifactStore:
    return ArtifactStore(tmp_path / "data")


def tmp_files(store: ArtifactStore) -> list:
    return list(store.tmp_dir.iterdir())


def part(name: str, value: bytes, *, filename: str | None = None,
         content_type: str | None = None) -> bytes:
    disposition = f'form-data; name="{name}"'
    if filename is not None:
        disposition += f'; filename="{filename}"'
    head = f"--{B}\r\nContent-Disposition: {disposition}\r\n"
    if content_type:
        head += f"Content-Type: {content_type}\r\n"
    return head.encode() + b"\r\n" + value + b"\r\n"


def body(*parts: bytes) -> bytes:
    return b"".join(parts) + f"--{B}--\r\n".encode()


class Lazy:
    """An async byte stream from a sync generator, counting the chunks handed out."""

    def __init__(self, gen):
        self.gen = gen
        self.chunks = 0
        self.exhausted = False

    def __aiter__(self):
        return self

    async def __anext__(self) -> bytes:
        try:
            chunk = next(self.gen)
        except StopIteration:
            self.exhausted = True
            raise StopAsyncIteration from None
        self.chunks += 1
        return chunk


def in_chunks(data: bytes, size: int = CHUNK):
    for i in range(0, len(data), size):
        yield data[i:i + size]


def gigabyte_field(name: str = "notes", total: int = GiB):
    """One field without a file name whose value is ``total`` bytes, never built in memory."""
    yield f'--{B}\r\nContent-Disposition: form-data; name="{name}"\r\n\r\n'.encode()
    block = b"A" * CHUNK
    for _ in range(total // CHUNK):
        yield block
    yield f"\r\n--{B}--\r\n".encode()


def many_parts(n: int = 10_000):
    for i in range(n):
        yield part(f"f{i}", b"v")
    yield f"--{B}--\r\n".encode()


def big_file(total: int, name: str = "file"):
    yield (f'--{B}\r\nContent-Disposition: form-data; name="{name}"; filename="x.csv"\r\n'
           f"Content-Type: text/csv\r\n\r\n").encode()
    block = b"1,2,3\n" * (CHUNK // 6)
    sent = 0
    while sent < total:
        yield block
        sent += len(block)
    yield f"\r\n--{B}--\r\n".encode()


def preamble(total: int, filler: bytes):
    block = filler * (CHUNK // len(filler))
    for _ in range(total // len(block)):
        yield block
    yield body(part("a", b"1"))


@contextmanager
def traced():
    """Yields a dict that gets ``peak`` (bytes) and ``seconds`` when the block exits."""
    out: dict = {}
    tracemalloc.start()
    t0 = time.perf_counter()
    try:
        yield out
    finally:
        out["seconds"] = time.perf_counter() - t0
        out["peak"] = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        print(f"[{out['seconds'] * 1000:.0f} ms, peak {out['peak'] / 1024:.0f} KiB]", end=" ")


async def parse_raw(store, stream, content_type=CT, *, limits=LIMITS, file_fields=("file",),
                    content_length=None) -> ParsedForm:
    async with parse_multipart(stream, content_type, store=store, file_fields=file_fields,
                               limits=limits, content_length=content_length) as form:
        return form


async def problem_of(store, stream, content_type=CT, **kw) -> Problem:
    with pytest.raises(Problem) as err:
        await parse_raw(store, stream, content_type, **kw)
    assert tmp_files(store) == []
    return err.value


# -- the app ------------------------------------------------------------------------------


def make_app(store: ArtifactStore, limits: FormLimits = LIMITS) -> Starlette:
    async def upload(request: Request) -> JSONResponse:
        async with parse_form(request, store=store, file_fields={"file", "labels"},
                              limits=limits) as form:
            files = {}
            for name, up in form.files.items():
                blob = store.commit_temp(up.temp_path, up.sha256, up.size)
                files[name] = {"sha256": blob.sha256, "size": blob.size,
                               "filename": up.filename, "content_type": up.content_type}
            if form.fields.get("fail") == "after-parse":
                raise Problem("the route rejected the content after parsing")
        return JSONResponse({"fields": form.fields, "files": files})

    async def problem(request: Request, exc: Exception) -> JSONResponse:
        assert isinstance(exc, Problem)
        return JSONResponse(exc.body(), status_code=exc.status, media_type=PROBLEM_JSON)

    return Starlette(routes=[Route("/upload", upload, methods=["POST"])],
                     exception_handlers={Problem: problem})


@pytest.fixture
async def aclient(store):
    transport = httpx.ASGITransport(app=make_app(store))
    async with httpx.AsyncClient(transport=transport, base_url="http://t") as c:
        yield c


def assert_problem(resp: httpx.Response, status: int, *words: str) -> dict:
    assert resp.status_code == status, resp.text
    assert resp.headers["content-type"] == PROBLEM_JSON
    doc = resp.json()
    assert doc["status"] == status and doc["title"] and doc["detail"]
    for word in words:
        assert word in doc["detail"], doc["detail"]
    return doc


# -- happy paths ----------------------------------------------------------------------------


@pytest.mark.anyio
async def test_a_normal_upload_through_the_app(aclient, store):
    data = b"t,Fz\n0,1\n0.004,2\n" * 1000
    resp = await aclient.post("/upload", data={"dataset": "snap", "group": "part03"},
                       files={"file": ("../../etc/passwd", data, "text/csv")})
    assert resp.status_code == 200, resp.text
    doc = resp.json()
    sha = hashlib.sha256(data).hexdigest()
    assert doc["fields"] == {"dataset": "snap", "group": "part03"}
    assert doc["files"]["file"] == {"sha256": sha, "size": len(data), "filename": "passwd",
                                    "content_type": "text/csv"}
    assert store.path_of(sha).read_bytes() == data  # stored under its digest only
    assert tmp_files(store) == []


@pytest.mark.anyio
async def test_reupload_is_idempotent_in_the_store(aclient, store):
    for _ in range(2):
        resp = await aclient.post("/upload", files={"file": ("a.csv", b"x\n1\n", "text/csv")})
        assert resp.status_code == 200
    assert len(list(store.root.glob("??/*"))) == 1 and tmp_files(store) == []


@pytest.mark.anyio
async def test_raw_body_split_into_one_byte_chunks(store):
    data = bytes(range(256)) * 40 + b"\r\n--not-the-boundary\r\n" + b"\r" * 50
    raw = body(part("dataset", "snäp".encode()), part("file", data, filename="r.bin"),
               part("empty", b""))
    form = await parse_raw(store, Lazy(in_chunks(raw, 1)))
    assert form.fields == {"dataset": "snäp", "empty": ""}
    up = form.files["file"]
    assert up.sha256 == hashlib.sha256(data).hexdigest() and up.size == len(data)
    assert up.filename == "r.bin" and up.content_type is None
    assert tmp_files(store) == []  # not committed, so removed on leaving the block


@pytest.mark.anyio
async def test_temp_file_lives_inside_the_block_and_commits(store):
    raw = body(part("file", b"abc", filename="a.csv", content_type="text/csv"))
    async with parse_multipart(Lazy(in_chunks(raw)), CT, store=store, file_fields={"file"},
                               limits=LIMITS) as form:
        up = form.files["file"]
        assert up.temp_path.parent == store.tmp_dir and up.temp_path.read_bytes() == b"abc"
        assert "a.csv" not in up.temp_path.name
        blob = store.commit_temp(up.temp_path, up.sha256, up.size)
    assert blob.path.read_bytes() == b"abc" and tmp_files(store) == []


@pytest.mark.anyio
async def test_limits_are_inclusive(store):
    limits = FormLimits(max_body_bytes=MiB, max_file_bytes=1000, max_parts=3,
                        max_field_bytes=10, max_fields_bytes=20)
    raw = body(part("a", b"0123456789"), part("b", b"0123456789"),
               part("file", b"z" * 1000, filename="f"))
    form = await parse_raw(store, Lazy(in_chunks(raw, 7)), limits=limits)
    assert form.fields == {"a": "0123456789", "b": "0123456789"}
    assert form.files["file"].size == 1000


@pytest.mark.anyio
async def test_the_epilogue_is_not_read(store):
    def gen():
        yield body(part("a", b"1"))
        while True:
            yield b"epilogue " * 1000

    stream = Lazy(gen())
    form = await parse_raw(store, stream)
    assert form.fields == {"a": "1"} and stream.chunks == 1


# -- abuse, raw bodies ----------------------------------------------------------------------


@pytest.mark.anyio
async def test_ten_thousand_parts(store):
    stream = Lazy(many_parts(10_000))
    with traced() as t:
        err = await problem_of(store, stream)
    assert err.status == 413 and "more than 16 parts" in err.detail
    assert stream.chunks == 17 and not stream.exhausted
    assert t["peak"] < 256 * 1024


@pytest.mark.anyio
async def test_a_gigabyte_field_without_a_file_name(store):
    stream = Lazy(gigabyte_field())
    with traced() as t:
        err = await problem_of(store, stream)
    assert err.status == 413 and err.extra["field"] == "notes"
    assert "exceeds the limit of 4096 bytes" in err.detail
    assert stream.chunks <= 2 and not stream.exhausted  # 64 KiB of the 1 GiB was read
    assert t["peak"] < 512 * 1024


@pytest.mark.anyio
async def test_a_gigabyte_field_even_under_a_huge_body_cap(store):
    limits = FormLimits(max_body_bytes=4 * GiB, max_field_bytes=MiB, max_fields_bytes=2 * MiB)
    stream = Lazy(gigabyte_field())
    with traced() as t:
        err = await problem_of(store, stream, limits=limits)
    assert err.status == 413 and err.extra["field"] == "notes"
    assert stream.chunks <= MiB // CHUNK + 3 and not stream.exhausted
    assert t["peak"] < 4 * MiB


@pytest.mark.anyio
@pytest.mark.parametrize("filler", [b"\r\n", b"preamble text "])
async def test_a_huge_preamble(store, filler):
    stream = Lazy(preamble(GiB, filler))
    with traced() as t:
        err = await problem_of(store, stream)
    assert err.status == 400
    assert stream.chunks == 1 and not stream.exhausted
    assert t["peak"] < 256 * 1024


@pytest.mark.anyio
async def test_a_body_over_the_total_cap_without_content_length(store):
    limits = FormLimits(max_body_bytes=2 * MiB, max_file_bytes=None)
    stream = Lazy(big_file(GiB))
    with traced() as t:
        err = await problem_of(store, stream, limits=limits)
    assert err.status == 413 and "request body exceeds the limit" in err.detail
    assert stream.chunks <= 2 * MiB // CHUNK + 3 and not stream.exhausted
    assert t["peak"] < 512 * 1024


@pytest.mark.anyio
async def test_a_file_over_its_cap(store):
    stream = Lazy(big_file(GiB))
    with traced() as t:
        err = await problem_of(store, stream)
    assert err.status == 413 and err.extra["field"] == "file"
    assert stream.chunks <= 4 * MiB // CHUNK + 3 and not stream.exhausted
    assert t["peak"] < 512 * 1024


@pytest.mark.anyio
async def test_a_second_file_over_its_cap_removes_the_first_too(store):
    def gen():
        yield part("labels", b"[]", filename="labels.json")
        yield from big_file(GiB)

    err = await problem_of(store, Lazy(gen()), file_fields=("file", "labels"))
    assert err.status == 413 and err.extra["field"] == "file"  # problem_of: tmp/ is empty


@pytest.mark.anyio
async def test_a_declared_content_length_over_the_cap_is_refused_unread(store):
    stream = Lazy(big_file(GiB))
    err = await problem_of(store, stream, content_length=str(GiB))
    assert err.status == 413 and stream.chunks == 0


@pytest.mark.anyio
async def test_a_lying_content_length_is_not_trusted(store):
    stream = Lazy(big_file(GiB))
    err = await problem_of(store, stream, content_length="100")
    assert err.status == 413 and not stream.exhausted


@pytest.mark.anyio
@pytest.mark.parametrize("content_length", ["-1", "1e9", "abc", "١٢"])
async def test_a_malformed_content_length(store, content_length):
    err = await problem_of(store, Lazy(in_chunks(body(part("a", b"1")))),
                           content_length=content_length)
    assert err.status == 400


@pytest.mark.anyio
@pytest.mark.parametrize("content_type", [
    "multipart/form-data",
    "multipart/form-data; boundary=",
    'multipart/form-data; boundary=""',
    "multipart/form-data; charset=utf-8",
    "multipart/form-data; boundary=" + "x" * 71,
    "multipart/form-data; boundary=bad\x01char",
    'multipart/form-data; boundary="unterminated',
    'multipart/form-data; boundary="ends-in-space "',
    "multipart//form-data; boundary=x",
    "multipart form-data; boundary=x",
    "; boundary=x",
])
async def test_a_malformed_content_type_or_boundary_is_400(store, content_type):
    stream = Lazy(in_chunks(body(part("a", b"1"))))
    err = await problem_of(store, stream, content_type)
    assert err.status == 400 and stream.chunks == 0


@pytest.mark.anyio
@pytest.mark.parametrize("content_type", [
    None, "", "application/json", "text/plain; boundary=x", "multipart/mixed; boundary=x",
    "application/x-www-form-urlencoded",
])
async def test_a_non_multipart_type_is_415(store, content_type):
    stream = Lazy(in_chunks(body(part("a", b"1"))))
    err = await problem_of(store, stream, content_type)
    assert err.status == 415 and stream.chunks == 0


@pytest.mark.anyio
async def test_a_body_with_another_boundary_is_400(store):
    err = await problem_of(store, Lazy(in_chunks(body(part("a", b"1")))),
                           "multipart/form-data; boundary=other")
    assert err.status == 400


@pytest.mark.anyio
@pytest.mark.parametrize(("raw", "words"), [
    (body(part("a", b"1"), part("a", b"2")), "more than once"),
    (body(part("notes", b"x", filename="n.txt")), "does not accept a file"),
    (body(part("file", b"x", filename="a"), part("file", b"y", filename="b")), "more than once"),
    (body(part("a", b"\xff\xfe")), "UTF-8"),
    (f"--{B}\r\nContent-Type: text/plain\r\n\r\nx\r\n--{B}--\r\n".encode(), "Content-Disposition"),
    (f'--{B}\r\nContent-Disposition: attachment; name="a"\r\n\r\nx\r\n--{B}--\r\n'.encode(),
     "form-data"),
    (f"--{B}\r\nContent-Disposition: form-data\r\n\r\nx\r\n--{B}--\r\n".encode(), "name"),
    (f'--{B}\r\nContent-Disposition: form-data; name="a"\r\nContent-Transfer-Encoding: base64'
     f"\r\n\r\neA==\r\n--{B}--\r\n".encode(), "Content-Transfer-Encoding"),
    (f'--{B}\r\nContent-Disposition: form-data; name="a"\r\nX-Long: {"v" * 10_000}\r\n\r\n'
     f"x\r\n--{B}--\r\n".encode(), "header size"),
    (f'--{B}\r\nContent-Disposition: form-data; name="a"\r\n' + "X: y\r\n" * 20 + "\r\n",
     "header count"),
    (body(part("file", b"12345", filename="a.csv"))[:-20], "closing boundary"),
    (b"", "closing boundary"),
])
async def test_malformed_bodies_are_400_and_leave_nothing(store, raw, words):
    raw = raw.encode() if isinstance(raw, str) else raw
    err = await problem_of(store, Lazy(in_chunks(raw, 13)))
    assert err.status == 400 and words in err.detail, err.detail


@pytest.mark.anyio
async def test_all_fields_together_are_capped(store):
    limits = FormLimits(max_parts=100, max_field_bytes=100, max_fields_bytes=1000)
    raw = body(*(part(f"f{i}", b"x" * 100) for i in range(20)))
    err = await problem_of(store, Lazy(in_chunks(raw)), limits=limits)
    assert err.status == 413 and "in total" in err.detail


# -- abuse through the app (httpx.ASGITransport streams the request body lazily) -------------


@pytest.mark.anyio
async def test_app_ten_thousand_parts(aclient, store):
    stream = Lazy(many_parts(10_000))
    with traced() as t:
        resp = await aclient.post("/upload", content=stream, headers={"content-type": CT})
    assert_problem(resp, 413, "parts")
    assert not stream.exhausted and tmp_files(store) == []
    assert t["peak"] < MiB


@pytest.mark.anyio
async def test_app_gigabyte_field(aclient, store):
    stream = Lazy(gigabyte_field())
    with traced() as t:
        resp = await aclient.post("/upload", content=stream, headers={"content-type": CT})
    doc = assert_problem(resp, 413, "notes")
    assert doc["field"] == "notes"
    assert stream.chunks <= 3 and not stream.exhausted and tmp_files(store) == []
    assert t["peak"] < MiB


@pytest.mark.anyio
async def test_app_huge_preamble(aclient, store):
    stream = Lazy(preamble(GiB, b"\r\n"))
    with traced() as t:
        resp = await aclient.post("/upload", content=stream, headers={"content-type": CT})
    assert_problem(resp, 400, "boundary")
    assert stream.chunks <= 2 and tmp_files(store) == []
    assert t["peak"] < MiB


@pytest.mark.anyio
async def test_app_chunked_body_over_the_cap(aclient, store):
    stream = Lazy(big_file(GiB))
    with traced() as t:
        resp = await aclient.post("/upload", content=stream, headers={"content-type": CT})
    assert "content-length" not in {k.lower() for k in resp.request.headers}
    assert_problem(resp, 413, "file")
    assert stream.chunks <= 4 * MiB // CHUNK + 3 and not stream.exhausted
    assert tmp_files(store) == [] and list(store.root.glob("??/*")) == []
    assert t["peak"] < 2 * MiB


@pytest.mark.anyio
@pytest.mark.parametrize(("content_type", "status"), [
    ("multipart/form-data", 400), ("multipart/form-data; boundary=", 400),
    ("multipart/form-data; boundary=" + "b" * 300, 400), ("not a media type", 400),
    ("application/json", 415), ("text/csv", 415),
])
async def test_app_bad_content_types(aclient, store, content_type, status):
    resp = await aclient.post("/upload", content=body(part("a", b"1")),
                              headers={"content-type": content_type})
    assert_problem(resp, status)
    assert tmp_files(store) == []


@pytest.mark.anyio
async def test_app_missing_content_type_is_415(aclient, store):
    resp = await aclient.post("/upload", content=b"--x--")
    assert_problem(resp, 415, "no Content-Type")


@pytest.mark.anyio
async def test_app_rejection_after_parsing_leaves_no_temp_file(aclient, store):
    resp = await aclient.post("/upload", data={"fail": "after-parse"},
                       files={"file": ("a.csv", b"1,2\n", "text/csv")})
    assert_problem(resp, 400, "rejected")
    assert tmp_files(store) == []


@pytest.mark.anyio
async def test_app_file_field_under_an_undeclared_name_is_400(aclient, store):
    resp = await aclient.post("/upload", files={"other": ("a.csv", b"1,2\n", "text/csv")})
    doc = assert_problem(resp, 400, "does not accept a file")
    assert doc["field"] == "other" and tmp_files(store) == []


@pytest.mark.anyio
async def test_ten_thousand_parts_parse_when_the_limit_allows_them(store):
    limits = FormLimits(max_parts=10_000, max_fields_bytes=MiB)
    stream = Lazy(many_parts(10_000))
    with traced() as t:
        form = await parse_raw(store, stream, limits=limits)
    assert len(form.fields) == 10_000 and stream.chunks == 10_001
    assert t["seconds"] < 10
