"""``/metrics`` in the Prometheus text format.

Two kinds of series, and why:

- **HTTP** (in this process): ``transient_http_requests_total{method, route, status}`` and
  the latency histogram ``transient_http_request_duration_seconds{method, route}``. The
  route is the matched route's template (``/v1/jobs/{job_id}``), never the raw path, so
  ids cannot blow up the label space; unmatched paths count as ``route="unmatched"`` and
  unusual methods as ``method="other"``. Each API replica counts its own requests.
- **Jobs and units** (read from the database at scrape time): units run in other
  processes — the local pool, Celery workers on other machines — so in-process counters
  would see none of them. The database is the one place that knows them all, so these are
  gauges of its current state, over every workspace: ``transient_jobs{status}``,
  ``transient_units{status}`` (``done`` and ``failed`` only grow, like counters, unless
  jobs are deleted), ``transient_queue_depth`` (pending units of running jobs: work
  waiting for a worker), and ``transient_unit_seconds`` — a summary without quantiles
  whose ``_sum`` and ``_count`` are the total run time and the number of done units, so
  ``rate(_sum) / rate(_count)`` is the mean unit duration over a window. A histogram
  cannot be rebuilt honestly at scrape time (its buckets would be recomputed from all
  rows, every time), so there is none. In the distributed mode,
  ``transient_broker_queue_messages`` is the Redis queue's length, when the broker answers.
  ``transient_database_up`` is 0 when the scrape could not read the database (the
  database series are then missing, not zero).

The database series are a **snapshot** refreshed at most every ``SNAPSHOT_S`` seconds
(5): a scrape within that window answers from memory, and while one scrape refreshes it
the others answer from the previous snapshot instead of waiting. So any number of
scrapers cost the database at most one set of aggregate queries per window, whatever the
size of the unit table. The series are then up to ``SNAPSHOT_S`` old, which is far below
any Prometheus scrape interval worth using.

With ``TRANSIENT_METRICS_TOKEN`` set, ``/metrics`` wants ``Authorization: Bearer <token>``
(401 otherwise); without it the endpoint is open like ``/healthz``, and operators must not
expose it publicly (it reveals how busy the service is, not any workspace's data).
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Iterable, Iterator

from prometheus_client import (
    CONTENT_TYPE_PLAIN_0_0_4,
    CollectorRegistry,
    Counter,
    Histogram,
    disable_created_metrics,
)
from prometheus_client import generate_latest as _generate_latest
from prometheus_client.core import GaugeMetricFamily, Metric, SummaryMetricFamily
from prometheus_client.registry import Collector
from sqlalchemy import func, select
from sqlalchemy.orm import Session, sessionmaker

from api.db import Job, JobUnit, read_only
from api.db.models import JOB_STATUSES, UNIT_STATUSES

log = logging.getLogger("transient.metrics")
# no ``*_created`` series (one per label set, doubling the exposition for nothing a
# Prometheus server uses); a process-wide switch of the client library
disable_created_metrics()

#: the methods counted by name; anything else is "other" (a bounded label set)
METHODS = frozenset({"GET", "HEAD", "POST", "PUT", "PATCH", "DELETE", "OPTIONS"})
UNMATCHED = "unmatched"
#: request latency buckets (seconds): health checks up to large uploads
BUCKETS = (0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0, 60.0)

#: the broker's queue length, or None when it cannot be asked
QueueLength = Callable[[], int | None]
#: seconds a snapshot of the database series is served before it is refreshed
SNAPSHOT_S = 5.0


class DatabaseCollector(Collector):
    """The job and unit series from the database, as a snapshot at most ``snapshot_s`` old."""

    def __init__(self, sessions: sessionmaker[Session],
                 queue_length: QueueLength | None = None, *, snapshot_s: float = SNAPSHOT_S,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.sessions = sessions
        self.queue_length = queue_length
        self.snapshot_s, self.clock = snapshot_s, clock
        self._snapshot: tuple[float, list[Metric]] | None = None
        self._refreshing = threading.Lock()

    def describe(self) -> Iterable[Metric]:
        return []  # no query at registration time

    def collect(self) -> Iterator[Metric]:
        yield from self._database_series()
        if self.queue_length is not None:
            yield from self._broker_series()

    def _database_series(self) -> list[Metric]:
        """The snapshot, refreshed by one scrape when it is older than ``snapshot_s``."""
        snapshot = self._snapshot
        fresh = snapshot is not None and self.clock() - snapshot[0] < self.snapshot_s
        if fresh or not self._refreshing.acquire(blocking=snapshot is None):
            return snapshot[1]  # fresh, or another scrape is refreshing it right now
        try:
            self._snapshot = (self.clock(), self._read())
        finally:
            self._refreshing.release()
        return self._snapshot[1]

    def _read(self) -> list[Metric]:
        up = GaugeMetricFamily("transient_database_up",
                               "1 if this scrape could read the database")
        try:
            families = self._from_database()
        except Exception as exc:  # a scrape must answer even when the database does not
            log.warning("metrics: cannot read the database: %s", exc)
            up.add_metric([], 0)
            families = []
        else:
            up.add_metric([], 1)
        return [up, *families]

    def _broker_series(self) -> Iterator[Metric]:
        if self.queue_length is not None:
            waiting = self.queue_length()
            if waiting is not None:
                yield GaugeMetricFamily("transient_broker_queue_messages",
                                        "unit messages waiting in the broker's queue",
                                        value=waiting)

    def _from_database(self) -> list[Metric]:
        with read_only(self.sessions) as s:
            jobs = dict(s.execute(select(Job.status, func.count()).group_by(Job.status)).all())
            units = dict(s.execute(select(JobUnit.status, func.count())
                                   .group_by(JobUnit.status)).all())
            done, seconds = s.execute(select(func.count(), func.coalesce(
                func.sum(JobUnit.seconds), 0.0)).where(JobUnit.status == "done")).one()
            waiting = s.scalar(select(func.count()).select_from(JobUnit)
                               .join(Job, Job.id == JobUnit.job_id)
                               .where(JobUnit.status == "pending", Job.status == "running"))
        job_gauge = GaugeMetricFamily("transient_jobs", "jobs by status (all workspaces)",
                                      labels=["status"])
        for status in JOB_STATUSES:
            job_gauge.add_metric([status], jobs.get(status, 0))
        unit_gauge = GaugeMetricFamily("transient_units", "job units by status (all jobs)",
                                       labels=["status"])
        for status in UNIT_STATUSES:
            unit_gauge.add_metric([status], units.get(status, 0))
        return [
            job_gauge, unit_gauge,
            GaugeMetricFamily("transient_queue_depth",
                              "pending units of running jobs (waiting for a worker)",
                              value=waiting),
            SummaryMetricFamily("transient_unit_seconds",
                                "run time of done units (sum and count over the database)",
                                count_value=done, sum_value=float(seconds)),
        ]


class Metrics:
    """One app's registry: its HTTP instruments and the database collector."""

    def __init__(self, sessions: sessionmaker[Session],
                 queue_length: QueueLength | None = None, **snapshot) -> None:
        """``snapshot``: ``snapshot_s`` and ``clock`` of the :class:`DatabaseCollector`."""
        self.registry = CollectorRegistry(auto_describe=False)
        self.requests = Counter("transient_http_requests", "HTTP requests answered",
                                ["method", "route", "status"], registry=self.registry)
        self.latency = Histogram("transient_http_request_duration_seconds",
                                 "time to answer an HTTP request", ["method", "route"],
                                 buckets=BUCKETS, registry=self.registry)
        self.registry.register(DatabaseCollector(sessions, queue_length, **snapshot))

    def observe(self, method: str, route: str, status: int, seconds: float) -> None:
        method = method if method in METHODS else "other"
        self.requests.labels(method, route, str(status)).inc()
        self.latency.labels(method, route).observe(seconds)

    def render(self) -> tuple[bytes, str]:
        """The exposition and its content type (text format 0.0.4, which every Prometheus
        version reads; the names need none of 1.0.0's escaping)."""
        return _generate_latest(self.registry), CONTENT_TYPE_PLAIN_0_0_4
