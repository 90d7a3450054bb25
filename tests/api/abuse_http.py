"""Raw-socket HTTP/1.1 requests with generator bodies, and probes of a server process.

Used by ``test_abuse.py``: :func:`raw_request` streams a body from an iterable (optionally
``Transfer-Encoding: chunked``) in a sender thread while the caller's thread waits for the
response, and records *when* the byte at a given body offset (the point where the server
has enough bytes to decide) was handed to the kernel. :class:`Probe` polls ``/healthz``
and samples the server's RSS and temp-file bytes while a request is in flight.
"""

from __future__ import annotations

import os
import socket
import threading
import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import httpx


@dataclass
class Outcome:
    status: int
    headers: dict[str, str]
    body: bytes
    sent: int                 # body bytes handed to the socket (before any chunk framing)
    complete: bool            # the whole body was sent
    answer_s: float           # from the decision point to the first response byte
    total_s: float            # from the request line to the first response byte
    stream_s: float           # from the request line to the sender's end
    send_error: str | None


@dataclass
class _Sender:
    sent: int = 0
    t_decide: float | None = None
    t_last: float | None = None
    t_end: float | None = None
    complete: bool = False
    error: str | None = None


def raw_request(port: int, method: str, path: str, headers: dict[str, str],
                body: Iterable[bytes] = (), *, chunked: bool = False, decide: int = 0,
                keep_sending: bool = False, timeout: float = 120.0) -> Outcome:
    """Send one request over a fresh connection; the body comes lazily from ``body``.

    ``decide`` is the body offset after which the server has enough bytes to answer;
    ``answer_s`` is measured from the moment the chunk holding that offset was sent (the
    end of the headers for ``decide=0``). Unless ``keep_sending``, the sender stops at the
    first response byte; with it, the sender goes on until the body is exhausted or the
    server closes the connection.
    """
    sock = socket.create_connection(("127.0.0.1", port), timeout=timeout)
    lines = [f"{method} {path} HTTP/1.1", f"Host: 127.0.0.1:{port}",
             *(f"{k}: {v}" for k, v in headers.items())]
    if chunked:
        lines.append("Transfer-Encoding: chunked")
    head = ("\r\n".join(lines) + "\r\n\r\n").encode("latin-1")
    answered = threading.Event()
    state = _Sender()
    t_start = time.monotonic()

    def send() -> None:
        try:
            sock.sendall(head)
            state.t_last = time.monotonic()
            if decide <= 0:
                state.t_decide = state.t_last
            for chunk in body:
                if answered.is_set() and not keep_sending:
                    return
                if not chunk:
                    continue
                sock.sendall(b"%x\r\n%s\r\n" % (len(chunk), chunk) if chunked else chunk)
                state.sent += len(chunk)
                state.t_last = time.monotonic()
                if state.t_decide is None and state.sent >= decide:
                    state.t_decide = state.t_last
            if chunked:
                sock.sendall(b"0\r\n\r\n")
            state.complete = True
        except OSError as exc:  # the server closed the connection: expected after a refusal
            state.error = f"{type(exc).__name__}: {exc}"
        finally:
            state.t_end = time.monotonic()

    sender = threading.Thread(target=send, daemon=True, name="abusive-sender")
    sender.start()
    try:
        buf = b""
        t_answer = None
        while b"\r\n\r\n" not in buf:
            data = sock.recv(65536)
            if not data:
                raise ConnectionError(f"closed without a response after {state.sent} bytes "
                                      f"({state.error})")
            if t_answer is None:
                t_answer = time.monotonic()
                answered.set()
            buf += data
        answered.set()
        raw_head, _, rest = buf.partition(b"\r\n\r\n")
        status_line, *header_lines = raw_head.decode("latin-1").split("\r\n")
        status = int(status_line.split()[1])
        response_headers = {}
        for line in header_lines:
            name, _, value = line.partition(":")
            response_headers[name.strip().lower()] = value.strip()
        length = int(response_headers.get("content-length", len(rest)))
        while len(rest) < length:
            data = sock.recv(65536)
            if not data:
                break
            rest += data
        sender.join(timeout if keep_sending else 10)
    finally:
        sock.close()
        sender.join(10)
    decided = state.t_decide if state.t_decide is not None else state.t_last or t_start
    return Outcome(status, response_headers, rest[:length], state.sent, state.complete,
                   max(0.0, t_answer - decided), t_answer - t_start,
                   (state.t_end or time.monotonic()) - t_start, state.error)


# -- the server process ----------------------------------------------------------------------


def proc_status(pid: int) -> dict[str, int]:
    """VmRSS and VmHWM of ``pid`` in bytes."""
    out = {}
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        key, _, value = line.partition(":")
        if key in ("VmRSS", "VmHWM"):
            out[key] = int(value.split()[0]) * 1024
    return out


def reset_peak_rss(pid: int) -> bool:
    """Reset VmHWM to the current RSS (``echo 5 > /proc/PID/clear_refs``, Linux >= 4.0)."""
    try:
        Path(f"/proc/{pid}/clear_refs").write_text("5")
    except OSError:
        return False
    return True


def tree_bytes(*roots: Path) -> int:
    total = 0
    for root in roots:
        for dirpath, _, files in os.walk(root):
            for name in files:
                try:
                    total += os.lstat(os.path.join(dirpath, name)).st_size
                except FileNotFoundError:
                    pass
    return total


@dataclass
class Probe:
    """While active: polls ``/healthz`` (1 s timeout) and samples RSS and temp bytes."""

    port: int
    pid: int
    temp_roots: tuple[Path, ...]
    interval_s: float = 0.05
    polls: list[tuple[int | None, float]] = field(default_factory=list)  # (status, seconds)
    rss_max: int = 0
    temp_max: int = 0

    def __post_init__(self) -> None:
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True, name="healthz-probe")

    def _sample(self) -> None:
        self.rss_max = max(self.rss_max, proc_status(self.pid)["VmRSS"])
        self.temp_max = max(self.temp_max, tree_bytes(*self.temp_roots))

    def _run(self) -> None:
        with httpx.Client(base_url=f"http://127.0.0.1:{self.port}", timeout=1.0) as client:
            while not self._stop.is_set() or len(self.polls) < 2:
                t0 = time.monotonic()
                try:
                    status = client.get("/healthz").status_code
                except httpx.HTTPError:
                    status = None
                self.polls.append((status, time.monotonic() - t0))
                self._sample()
                self._stop.wait(self.interval_s)

    def __enter__(self) -> Probe:
        self._sample()
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(30)

    @property
    def bad_polls(self) -> list[tuple[int | None, float]]:
        return [(s, t) for s, t in self.polls if s != 200 or t >= 1.0]

    @property
    def max_poll_s(self) -> float:
        return max((t for _, t in self.polls), default=0.0)
