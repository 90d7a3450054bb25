"""Ingest throughput and server memory of one large CSV upload over real HTTP.

    .venv/bin/python benchmarks/bench_ingest.py [--size-mb 100] [--runs 3]

Writes a ~``--size-mb`` MB CSV (header ``t,Fx,Fy,Fz,Tx,Ty,Tz``, a 250 Hz time column,
random floats printed with full precision) in a temp dir, starts ``transient serve`` on a
free port with that temp dir as its data directory, and uploads the file ``--runs``
times as multipart (``file``, ``group``, ``events = []``), streamed from disk by httpx,
each time into a new dataset and with one value of the last row changed (same size), so
every upload is new content, ingested and stored, not deduplicated. The first
``--warmup`` uploads are not timed into the median (the first is reported as the cold
case).

Measured per upload: the wall time of the request, and the server's peak RSS (``VmHWM``
of /proc/<pid>/status), reported over the server's idle RSS (read after start-up, before
any upload; memory its allocators keep from an earlier upload counts against it) and
over the RSS just before the request. The high-water mark is reset before each upload
by writing ``5`` to /proc/<pid>/clear_refs; where that is not permitted every upload
gets a fresh server process. The peer is
``core.recordings.read_csv`` on the same file in this process (the parse alone, no HTTP,
no hashing, no store). MB are 10⁶ bytes; the memory multiple is over the file size.
"""

from __future__ import annotations

import argparse
import contextlib
import shutil
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx
import numpy as np
from _common import machine, median_seconds

from core.recordings import read_csv

HEADER = "t,Fx,Fy,Fz,Tx,Ty,Tz"
RATE_HZ = 250
MB = 1_000_000
TRANSIENT = Path(sys.executable).with_name("transient")


def write_csv(path: Path, size_bytes: int, seed: int = 0) -> tuple[int, int]:
    """A CSV of at least ``size_bytes``: (data rows, offset of the last row's Tz digits).

    The last row's Tz is ``0.000000``; :func:`stamp` rewrites its six digits in place,
    so every upload has new content (a new raw blob and a new array) of the same size.
    """
    rng = np.random.default_rng(seed)
    rows, block = 0, 20_000
    with path.open("w", newline="") as out:
        out.write(HEADER + "\n")
        while out.tell() < size_bytes:
            t = (np.arange(rows, rows + block) / RATE_HZ).tolist()
            values = rng.standard_normal((block, 6)).tolist()
            out.write("".join(f"{ti!r},{','.join(map(repr, v))}\n"
                              for ti, v in zip(t, values, strict=True)))
            rows += block
        out.write(f"{rows / RATE_HZ!r},{','.join(map(repr, rng.standard_normal(5).tolist()))},")
        offset = out.tell() + len("0.")
        out.write("0.000000\n")
    return rows + 1, offset


def stamp(path: Path, offset: int, k: int) -> None:
    """Make the file's content unique to upload ``k`` (one value, same length)."""
    with path.open("r+b") as f:
        f.seek(offset)
        f.write(f"{k % 1_000_000:06d}".encode())


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def proc_status(pid: int) -> dict[str, int]:
    """VmRSS and VmHWM of ``pid`` in bytes."""
    out = {}
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        key, _, value = line.partition(":")
        if key in ("VmRSS", "VmHWM"):
            out[key] = int(value.split()[0]) * 1024
    return out


def reset_hwm(pid: int) -> bool:
    """Reset VmHWM to the current RSS (Linux ≥ 4.0); False where not permitted."""
    try:
        Path(f"/proc/{pid}/clear_refs").write_text("5")
    except OSError:
        return False
    status = proc_status(pid)
    return status["VmHWM"] <= status["VmRSS"] + (1 << 20)


class Server:
    """``transient serve`` on a free port over ``data_dir``; its API key and a client."""

    def __init__(self, data_dir: Path) -> None:
        self.data_dir = data_dir
        self.port = free_port()
        self.log = (data_dir.parent / f"serve-{self.port}.log").open("wb")
        self.proc = subprocess.Popen(
            [str(TRANSIENT), "serve", "--port", str(self.port), "--data-dir", str(data_dir)],
            stdout=self.log, stderr=subprocess.STDOUT)
        base = f"http://127.0.0.1:{self.port}"
        deadline = time.monotonic() + 60
        while True:
            if self.proc.poll() is not None:
                raise RuntimeError(f"transient serve exited with {self.proc.returncode}; "
                                   f"see {self.log.name}")
            with contextlib.suppress(httpx.TransportError):
                if httpx.get(f"{base}/readyz", timeout=2).status_code == 200:
                    break
            if time.monotonic() > deadline:
                raise RuntimeError("transient serve did not become ready in 60 s")
            time.sleep(0.2)
        time.sleep(0.5)  # let start-up settle before the idle RSS is read
        self.idle_rss = proc_status(self.proc.pid)["VmRSS"]
        key = (data_dir / "api-key").read_text().strip()
        self.client = httpx.Client(base_url=base, timeout=600,
                                   headers={"Authorization": f"Bearer {key}"})
        self.datasets = 0

    @property
    def pid(self) -> int:
        return self.proc.pid

    def new_dataset(self) -> str:
        self.datasets += 1
        r = self.client.post("/v1/datasets", json={"name": f"bench-{self.datasets}"})
        r.raise_for_status()
        return r.json()["id"]

    def upload(self, dataset_id: str, path: Path) -> dict:
        with path.open("rb") as f:  # httpx streams a file object in chunks
            r = self.client.post(f"/v1/datasets/{dataset_id}/recordings",
                                 data={"group": "bench", "events": "[]"},
                                 files={"file": (path.name, f, "text/csv")})
        if r.status_code != 201:
            raise RuntimeError(f"upload answered {r.status_code}: {r.text[:500]}")
        return r.json()

    def close(self) -> None:
        self.client.close()
        self.proc.terminate()
        try:
            self.proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self.log.close()


def measured_upload(server: Server, path: Path, *, reset: bool) -> dict[str, float]:
    """One upload into a new dataset: wall time, RSS before, peak RSS during."""
    dataset_id = server.new_dataset()
    if reset and not reset_hwm(server.pid):
        raise RuntimeError("VmHWM could not be reset")
    before = proc_status(server.pid)
    start = time.perf_counter()
    row = server.upload(dataset_id, path)
    seconds = time.perf_counter() - start
    after = proc_status(server.pid)
    return {"seconds": seconds, "rss_before": before["VmRSS"], "peak": after["VmHWM"],
            "idle": server.idle_rss, "n_samples": row["n_samples"], "sha256": row["sha256"]}


def run_uploads(root: Path, path: Path, offset: int, runs: int,
                warmup: int) -> tuple[list[dict], str]:
    """``warmup`` + ``runs`` uploads, each measured (the first one in a fresh server is
    the cold case), on one server if VmHWM can be reset, else a fresh server (and data
    dir) per upload."""
    server = Server(root / "data-0")
    try:
        if reset_hwm(server.pid):
            results = []
            for k in range(warmup + runs):
                stamp(path, offset, k + 1)
                results.append(measured_upload(server, path, reset=True))
            return results, "one server, VmHWM reset per upload"
    finally:
        server.close()
    results = []
    for k in range(warmup + runs):
        server = Server(root / f"data-{k + 1}")
        stamp(path, offset, k + 1)
        try:
            results.append(measured_upload(server, path, reset=False))
        finally:
            server.close()
    return results, "a fresh server per upload (clear_refs not permitted)"


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--size-mb", type=float, default=100)
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--warmup", type=int, default=1,
                        help="uploads before the timed ones (memory is measured for all)")
    args = parser.parse_args()
    if args.runs < 1:
        parser.error("--runs must be ≥ 1")

    root = Path(tempfile.mkdtemp(prefix="transient-bench-ingest-"))
    try:
        path = root / "ingest.csv"
        n_rows, offset = write_csv(path, int(args.size_mb * MB))
        size = path.stat().st_size
        uploads, mode = run_uploads(root, path, offset, args.runs, args.warmup)
        assert all(u["n_samples"] == n_rows for u in uploads), "server read a different count"
        assert len({u["sha256"] for u in uploads}) == len(uploads), "an upload was deduplicated"
        timed = uploads[args.warmup:]
        t_upload = statistics.median(u["seconds"] for u in timed)
        t_read = median_seconds(lambda: read_csv(path, file=path.name), runs=args.runs)
        over_idle = max(u["peak"] - u["idle"] for u in uploads)
        over_before = statistics.median(u["peak"] - u["rss_before"] for u in uploads)
        first = uploads[0]

        command = " ".join(["benchmarks/bench_ingest.py", *sys.argv[1:]])
        print(f"command: `.venv/bin/python {command}`\n")
        print(f"machine: {machine()}\n")
        print(f"file: {size / MB:.1f} MB ({size} bytes), {n_rows} rows × 7 columns "
              f"({HEADER}), {RATE_HZ} Hz; memory: {mode}; "
              f"server idle RSS {first['idle'] / MB:.0f} MB\n")
        print("| measure | runs | median / value | MB/s or × file |")
        print("|---|---|---|---|")
        print(f"| upload `POST /v1/datasets/{{id}}/recordings`, wall | {len(timed)} "
              f"(+{args.warmup} warm-up) | {t_upload:.2f} s | {size / MB / t_upload:.0f} MB/s |")
        print(f"| first (cold) upload, wall | 1 | {first['seconds']:.2f} s | "
              f"{size / MB / first['seconds']:.0f} MB/s |")
        print(f"| `core.recordings.read_csv` in process (peer) | {args.runs} | "
              f"{t_read:.2f} s | {size / MB / t_read:.0f} MB/s |")
        print(f"| HTTP + hashing + store, i.e. upload − read_csv | — | "
              f"{t_upload - t_read:.2f} s | — |")
        print(f"| server peak RSS − idle RSS (max over uploads) | {len(uploads)} | "
              f"{over_idle / MB:.0f} MB | {over_idle / size:.2f}× |")
        print(f"| server peak RSS − RSS just before the upload | {len(uploads)} | "
              f"{over_before / MB:.0f} MB | {over_before / size:.2f}× |")
        print(f"| server absolute peak RSS (max) | {len(uploads)} | "
              f"{max(u['peak'] for u in uploads) / MB:.0f} MB | — |")
        per_run = ", ".join(f"{u['seconds']:.2f} s / {u['rss_before'] / MB:.0f}→"
                            f"{u['peak'] / MB:.0f} MB"
                            for u in uploads)
        print(f"\nper upload (wall / RSS before→peak), warm-up first: {per_run}")
    finally:
        shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main()
