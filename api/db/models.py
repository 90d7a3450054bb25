"""The database schema: SQLAlchemy 2.0 typed models on one :class:`Base`.

Every object belongs to one workspace. Identifiers are UUID strings (``String(36)``)
generated in Python, so they are known before the INSERT and identical on SQLite and
PostgreSQL. Timestamps are timezone-aware UTC (:class:`UTCDateTime`). Changing this
file needs a new revision in ``migrations/versions`` (autogenerate against a database at
head must find no difference; ``tests/api/test_migrations.py`` checks it).
"""

from __future__ import annotations

import uuid
from datetime import UTC, datetime
from typing import Any, ClassVar

from sqlalchemy import (
    JSON,
    DateTime,
    Dialect,
    Float,
    ForeignKey,
    Index,
    Integer,
    MetaData,
    String,
    Text,
    TypeDecorator,
    UniqueConstraint,
    text,
)
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, relationship

# Named constraints make autogenerate (and batch migrations on SQLite) stable.
NAMING_CONVENTION = {
    "ix": "ix_%(column_0_label)s",
    "uq": "uq_%(table_name)s_%(column_0_N_name)s",
    "ck": "ck_%(table_name)s_%(constraint_name)s",
    "fk": "fk_%(table_name)s_%(column_0_name)s_%(referred_table_name)s",
    "pk": "pk_%(table_name)s",
}


def new_id() -> str:
    return str(uuid.uuid4())


def utcnow() -> datetime:
    return datetime.now(UTC)


class UTCDateTime(TypeDecorator[datetime]):
    """An aware UTC ``datetime`` on every backend.

    PostgreSQL stores ``timestamptz``; SQLite has no time zones, so the value is stored as
    naive UTC and made aware again on load. Naive values are refused on the way in.
    """

    impl = DateTime(timezone=True)
    cache_ok = True

    def process_bind_param(self, value: datetime | None, dialect: Dialect) -> datetime | None:
        if value is None:
            return None
        if value.tzinfo is None:
            raise ValueError("naive datetime given; use an aware UTC datetime")
        value = value.astimezone(UTC)
        return value.replace(tzinfo=None) if dialect.name == "sqlite" else value

    def process_result_value(self, value: datetime | None, dialect: Dialect) -> datetime | None:
        if value is None:
            return None
        return value.replace(tzinfo=UTC) if value.tzinfo is None else value.astimezone(UTC)


class Base(DeclarativeBase):
    metadata = MetaData(naming_convention=NAMING_CONVENTION)
    type_annotation_map: ClassVar[dict[Any, Any]] = {
        datetime: UTCDateTime(), dict[str, Any]: JSON, list[Any]: JSON}


class Workspace(Base):
    __tablename__ = "workspaces"

    id: Mapped[str] = mapped_column(String(36), primary_key=True, default=new_id)
    name: Mapped[str] = mapped_column(String(100), unique=True)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    #: signs the webhooks of the workspace's jobs (HMAC-SHA256); kept in clear because the
    #: service must sign with it; shown to the user once, when made (api/webhooks)
    webhook_secret: Mapped[str | None] = mapped_column(String(100), default=None)
    webhook_secret_created_at: Mapped[datetime | None] = mapped_column(default=None)
    #: when a unit of the workspace's jobs was last claimed: claims go to the workspace
    #: that waited longest (``api.jobs.lifecycle.claim``), round-robin across workspaces
    last_claim_at: Mapped[datetime | None] = mapped_column(default=None)

    api_keys: Mapped[list[ApiKey]] = relationship(
        back_populates="workspace", cascade="all, delete-orphan", passive_deletes=True)
    datasets: Mapped[list[Dataset]] = relationship(
        back_populates="workspace", cascade="all, delete-orphan", passive_deletes=True)

    def __repr__(self) -> str:
        return f"Workspace(id={self.id!r}, name={self.name!r})"


class ApiKey(Base):
    """An API key, stored only as the SHA-256 of the whole key plus its public prefix."""

    __tablename__ = "api_keys"

    id: Mapped[str] = mapped_column(String(36), primary_key=True, default=new_id)
    workspace_id: Mapped[str] = mapped_column(
        String(36), ForeignKey("workspaces.id", ondelete="CASCADE"), index=True)
    prefix: Mapped[str] = mapped_column(String(12), unique=True)
    secret_hash: Mapped[str] = mapped_column(String(64))
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    revoked_at: Mapped[datetime | None] = mapped_column(default=None)

    workspace: Mapped[Workspace] = relationship(back_populates="api_keys")

    def __repr__(self) -> str:  # never the hash
        return f"ApiKey(prefix={self.prefix!r}, revoked={self.revoked_at is not None})"


class Dataset(Base):
    __tablename__ = "datasets"
    __table_args__ = (UniqueConstraint("workspace_id", "name"),)

    id: Mapped[str] = mapped_column(String(36), primary_key=True, default=new_id)
    workspace_id: Mapped[str] = mapped_column(
        String(36), ForeignKey("workspaces.id", ondelete="CASCADE"))
    name: Mapped[str] = mapped_column(String(200))
    channels: Mapped[list[Any] | None] = mapped_column(default=None)
    sample_rate_hz: Mapped[float | None] = mapped_column(Float, default=None)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)

    workspace: Mapped[Workspace] = relationship(back_populates="datasets")
    recordings: Mapped[list[Recording]] = relationship(
        back_populates="dataset", cascade="all, delete-orphan", passive_deletes=True)

    def __repr__(self) -> str:
        return f"Dataset(id={self.id!r}, name={self.name!r})"


class Recording(Base):
    """One uploaded recording: the raw upload's hash and the normalised array's hash.

    ``original_name`` is metadata only; files on disk are named by their hashes.
    ``events`` is a list of ``{"label": str, "index": int}`` (plus ``"attributes"``
    when the event has some); ``attributes`` the recording's; ``t0`` the first sample's
    time on the file's clock (events given by ``t`` may use that clock).
    """

    __tablename__ = "recordings"
    __table_args__ = (
        UniqueConstraint("dataset_id", "sha256"),
        Index(None, "workspace_id"),
    )

    id: Mapped[str] = mapped_column(String(36), primary_key=True, default=new_id)
    workspace_id: Mapped[str] = mapped_column(
        String(36), ForeignKey("workspaces.id", ondelete="CASCADE"))
    dataset_id: Mapped[str] = mapped_column(
        String(36), ForeignKey("datasets.id", ondelete="CASCADE"))
    sha256: Mapped[str] = mapped_column(String(64))
    format: Mapped[str] = mapped_column(String(32))
    array_sha256: Mapped[str] = mapped_column(String(64))
    group: Mapped[str] = mapped_column(String(200))
    events: Mapped[list[Any]] = mapped_column(default=list)
    n_samples: Mapped[int] = mapped_column(Integer)
    channels: Mapped[list[Any]] = mapped_column()
    sample_rate_hz: Mapped[float] = mapped_column(Float)
    original_name: Mapped[str | None] = mapped_column(Text, default=None)
    attributes: Mapped[dict[str, Any]] = mapped_column(default=dict,
                                                       server_default=text("'{}'"))
    t0: Mapped[float] = mapped_column(Float, default=0.0, server_default=text("0"))
    #: how the file was read (sample_rate_hz, time_column, time_unit, channel_map,
    #: resample as given), so that an export imports back to the same recording
    read_options: Mapped[dict[str, Any]] = mapped_column(default=dict,
                                                         server_default=text("'{}'"))
    created_at: Mapped[datetime] = mapped_column(default=utcnow)

    workspace: Mapped[Workspace] = relationship()
    dataset: Mapped[Dataset] = relationship(back_populates="recordings")

    def __repr__(self) -> str:
        return f"Recording(id={self.id!r}, group={self.group!r}, sha256={self.sha256[:12]!r})"


#: job statuses (SPEC §5); the last three are final
JOB_STATUSES = ("queued", "running", "succeeded", "failed", "cancelled")
FINAL_STATUSES = ("succeeded", "failed", "cancelled")
#: unit statuses: ``pending`` (claimable), ``running`` (leased), ``done`` (has its record),
#: ``failed`` (delivery cap or error), ``cancelled`` (its job was cancelled first)
UNIT_STATUSES = ("pending", "running", "done", "failed", "cancelled")


class Job(Base):
    """A training job: its spec, where it is, and the content addresses of its outputs.

    The row is the job's truth; queues only carry hints. ``stage`` is the stage whose units
    are being run; the reducer that sees its last unit done moves it on, under this row's lock.
    """

    __tablename__ = "jobs"
    __table_args__ = (Index(None, "workspace_id", "status"), Index(None, "status"))

    id: Mapped[str] = mapped_column(String(36), primary_key=True, default=new_id)
    workspace_id: Mapped[str] = mapped_column(
        String(36), ForeignKey("workspaces.id", ondelete="CASCADE"))
    #: None once the dataset is deleted (the job, its result and its models stay)
    dataset_id: Mapped[str | None] = mapped_column(
        String(36), ForeignKey("datasets.id", ondelete="SET NULL"), index=True)
    model_name: Mapped[str] = mapped_column(String(100))
    spec: Mapped[dict[str, Any]] = mapped_column()
    status: Mapped[str] = mapped_column(String(16), default="queued")
    stage: Mapped[str] = mapped_column(String(32))
    stage_number: Mapped[int] = mapped_column(Integer, default=1)
    stage_count: Mapped[int] = mapped_column(Integer)
    prepared_sha256: Mapped[str] = mapped_column(String(64))
    samples_sha256: Mapped[str] = mapped_column(String(64))
    #: the raw sha256 of every recording the job was submitted with (its lineage)
    recordings: Mapped[list[Any]] = mapped_column(default=list)
    result_sha256: Mapped[str | None] = mapped_column(String(64), default=None)
    report_sha256: Mapped[str | None] = mapped_column(String(64), default=None)
    error: Mapped[str | None] = mapped_column(Text, default=None)
    #: where to POST {job_id, status, model} when the job ends (api/webhooks)
    notify_url: Mapped[str | None] = mapped_column(String(2048), default=None)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    started_at: Mapped[datetime | None] = mapped_column(default=None)
    finished_at: Mapped[datetime | None] = mapped_column(default=None)
    cancelled_at: Mapped[datetime | None] = mapped_column(default=None)

    def __repr__(self) -> str:
        return f"Job(id={self.id!r}, status={self.status!r}, stage={self.stage!r})"


#: webhook delivery statuses: ``pending`` (due at ``next_attempt_at``), ``delivered``
#: (a 2xx answer), ``failed`` (attempts exhausted, or the target refused for good)
DELIVERY_STATUSES = ("pending", "delivered", "failed")


class WebhookDelivery(Base):
    """The outbox of webhooks: one row per ended job with a ``notify_url``, added in the
    transaction of the job's final transition, sent after it by ``transient serve``
    (``workers/webhooks.py``). ``payload`` is the exact body that is signed and sent on
    every attempt; ``attempts`` counts the sends, the last answer is recorded."""

    __tablename__ = "webhook_deliveries"
    __table_args__ = (Index(None, "status", "next_attempt_at"),
                      Index(None, "workspace_id", "created_at"))

    id: Mapped[str] = mapped_column(String(36), primary_key=True, default=new_id)
    workspace_id: Mapped[str] = mapped_column(
        String(36), ForeignKey("workspaces.id", ondelete="CASCADE"))
    job_id: Mapped[str] = mapped_column(
        String(36), ForeignKey("jobs.id", ondelete="CASCADE"), index=True)
    url: Mapped[str] = mapped_column(String(2048))
    payload: Mapped[str] = mapped_column(Text)
    status: Mapped[str] = mapped_column(String(16), default="pending")
    attempts: Mapped[int] = mapped_column(Integer, default=0)
    next_attempt_at: Mapped[datetime] = mapped_column(default=utcnow)
    last_attempt_at: Mapped[datetime | None] = mapped_column(default=None)
    last_status_code: Mapped[int | None] = mapped_column(Integer, default=None)
    last_error: Mapped[str | None] = mapped_column(Text, default=None)
    delivered_at: Mapped[datetime | None] = mapped_column(default=None)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)

    def __repr__(self) -> str:
        return f"WebhookDelivery(job={self.job_id!r}, status={self.status!r})"


class JobUnit(Base):
    """One unit of a job's stage (``core.search.Unit``), with its lease and its record.

    ``record`` is written once, by an idempotent update on (job, stage, key). A unit row
    whose ``dispatched_at`` is NULL while pending is an outbox entry: committed with the
    state change that made it, published to the broker after the commit.
    """

    __tablename__ = "job_units"
    __table_args__ = (
        UniqueConstraint("job_id", "stage", "key"),
        Index(None, "status", "dispatched_at"),
    )

    id: Mapped[str] = mapped_column(String(36), primary_key=True, default=new_id)
    job_id: Mapped[str] = mapped_column(
        String(36), ForeignKey("jobs.id", ondelete="CASCADE"), index=True)
    stage: Mapped[str] = mapped_column(String(32))
    seq: Mapped[int] = mapped_column(Integer)
    key: Mapped[str] = mapped_column(String(400))
    task: Mapped[dict[str, Any]] = mapped_column()
    status: Mapped[str] = mapped_column(String(16), default="pending")
    deliveries: Mapped[int] = mapped_column(Integer, default=0)
    token: Mapped[str | None] = mapped_column(String(36), default=None)
    worker: Mapped[str | None] = mapped_column(String(200), default=None)
    lease_until: Mapped[datetime | None] = mapped_column(default=None)
    dispatched_at: Mapped[datetime | None] = mapped_column(default=None)
    started_at: Mapped[datetime | None] = mapped_column(default=None)
    finished_at: Mapped[datetime | None] = mapped_column(default=None)
    seconds: Mapped[float | None] = mapped_column(Float, default=None)
    record: Mapped[dict[str, Any] | None] = mapped_column(default=None)
    error: Mapped[str | None] = mapped_column(Text, default=None)

    def __repr__(self) -> str:
        return f"JobUnit({self.stage}:{self.key}, status={self.status!r})"


class Model(Base):
    """A named detector of a workspace; its versions are numbered 1, 2, … without gaps.

    ``latest_version`` is the counter: a new version takes ``latest_version + 1`` under
    this row's lock, so two jobs finishing at once get different numbers.
    """

    __tablename__ = "models"
    __table_args__ = (UniqueConstraint("workspace_id", "name"),)

    id: Mapped[str] = mapped_column(String(36), primary_key=True, default=new_id)
    workspace_id: Mapped[str] = mapped_column(
        String(36), ForeignKey("workspaces.id", ondelete="CASCADE"))
    name: Mapped[str] = mapped_column(String(100))
    latest_version: Mapped[int] = mapped_column(Integer, default=0)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)


class ModelVersion(Base):
    """One immutable version: the job that made it, its lineage, metrics and bundle."""

    __tablename__ = "model_versions"
    __table_args__ = (UniqueConstraint("model_id", "version"), Index(None, "workspace_id"))

    id: Mapped[str] = mapped_column(String(36), primary_key=True, default=new_id)
    model_id: Mapped[str] = mapped_column(String(36), ForeignKey("models.id",
                                                                 ondelete="CASCADE"))
    workspace_id: Mapped[str] = mapped_column(
        String(36), ForeignKey("workspaces.id", ondelete="CASCADE"))
    version: Mapped[int] = mapped_column(Integer)
    # not unique: a re-thresholded version (SPEC §5 …/threshold) shares its parent's job
    job_id: Mapped[str] = mapped_column(String(36), ForeignKey("jobs.id", ondelete="RESTRICT"),
                                        index=True)
    dataset_id: Mapped[str] = mapped_column(String(36))
    kind: Mapped[str] = mapped_column(String(32))
    selected: Mapped[dict[str, Any]] = mapped_column()
    lineage: Mapped[dict[str, Any]] = mapped_column()
    bundle_sha256: Mapped[str] = mapped_column(String(64))
    bundle_bytes: Mapped[int] = mapped_column(Integer)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)


class ModelAlias(Base):
    """A movable name (e.g. ``production``) for one version of a model."""

    __tablename__ = "model_aliases"

    model_id: Mapped[str] = mapped_column(String(36), ForeignKey("models.id",
                                                                 ondelete="CASCADE"),
                                          primary_key=True)
    alias: Mapped[str] = mapped_column(String(100), primary_key=True)
    version: Mapped[int] = mapped_column(Integer)
    updated_at: Mapped[datetime] = mapped_column(default=utcnow, onupdate=utcnow)
