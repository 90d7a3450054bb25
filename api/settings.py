"""Service settings from ``TRANSIENT_*`` environment variables (SPEC §6).

Embedded mode needs nothing: the data directory (``TRANSIENT_DATA_DIR``, default
``./transient-data``) holds the SQLite database and the artifacts. Distributed mode sets
``TRANSIENT_DATABASE_URL`` (PostgreSQL), ``TRANSIENT_BROKER_URL`` (Redis) and
``TRANSIENT_ARTIFACTS_DIR`` (shared storage).

Command-line options win over the environment: pass them as keyword arguments, e.g.
``load_settings(data_dir=args.data_dir)``; ``None`` values are ignored there.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

from pydantic import Field, ValidationError, field_validator, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict
from sqlalchemy.engine import URL, make_url
from sqlalchemy.exc import ArgumentError

ENV_PREFIX = "TRANSIENT_"
KiB, MiB, GiB = 1 << 10, 1 << 20, 1 << 30

#: the file name of the embedded SQLite database inside the data directory
SQLITE_FILE = "transient.db"


class SettingsError(ValueError):
    """Invalid settings, explained in one message naming the ``TRANSIENT_*`` variables."""


class ServiceSettings(BaseSettings):
    """Every setting of the service; read from ``TRANSIENT_<NAME>`` (case-insensitive)."""

    model_config = SettingsConfigDict(
        env_prefix=ENV_PREFIX, case_sensitive=False, extra="forbid", frozen=True,
        validate_default=True,
    )

    data_dir: Path = Path("transient-data")
    database_url: str | None = None
    artifacts_dir: Path | None = None
    broker_url: str | None = None

    max_upload_bytes: int = Field(GiB, gt=0)
    # the recording upload form has 11 fields (file, group, events, attributes, ...)
    max_multipart_parts: int = Field(16, gt=0)
    max_field_bytes: int = Field(MiB, gt=0)
    max_json_bytes: int = Field(MiB, gt=0)
    zip_max_members: int = Field(10_000, gt=0)
    zip_max_ratio: float = Field(200.0, ge=1.0)
    zip_max_bytes: int = Field(4 * GiB, gt=0)
    max_running_jobs: int = Field(2, gt=0)

    # limits per request, key and workspace (see api/limits.py and docs/deployment.md)
    max_channels: int = Field(64, gt=0, le=100_000)
    max_events_per_recording: int = Field(10_000, gt=0)
    max_units_per_job: int = Field(10_000, gt=0)
    max_queued_jobs: int = Field(20, gt=0)
    queue_retry_after_s: int = Field(30, gt=0, le=86_400)
    max_workspace_bytes: int = Field(50 * GiB, gt=0)
    # a token bucket per API key in each API process; 0 turns the limit off
    rate_limit_per_s: float = Field(50.0, ge=0)
    rate_limit_burst: int = Field(500, gt=0)
    # when set, /metrics wants Authorization: Bearer <this token>
    metrics_token: str | None = Field(None, min_length=16)

    # jobs (see api/jobs/lifecycle.py and workers/)
    workers: int | None = Field(None, gt=0)
    lease_s: float = Field(30.0, gt=0)
    max_deliveries: int = Field(3, gt=0)
    unit_time_limit_s: float = Field(3600.0, gt=0)
    visibility_timeout_s: float = Field(7200.0, gt=0)
    redispatch_after_s: float = Field(30.0, gt=0)
    relay_interval_s: float = Field(1.0, gt=0)

    # webhooks (see api/webhooks and workers/webhooks.py): a job's notify_url is POSTed
    # from the service itself, so by default it may not point at loopback, private,
    # link-local or other non-public addresses (SSRF); WEBHOOK_ALLOWED_HOSTS (comma
    # separated; ``*.example.com`` matches subdomains) restricts targets to those hosts
    # and lets them be internal; WEBHOOK_ALLOW_PRIVATE lifts the address check for all
    webhook_allowed_hosts: str = ""
    webhook_allow_private: bool = False
    webhook_max_attempts: int = Field(8, gt=0, le=50)
    webhook_retry_base_s: float = Field(5.0, gt=0)
    webhook_retry_max_s: float = Field(3600.0, gt=0)
    webhook_timeout_s: float = Field(10.0, gt=0, le=300)

    # logs (see api/observability/logs.py): one JSON object per line, or text for a terminal
    log_format: Literal["json", "text"] = "json"
    log_level: Literal["debug", "info", "warning", "error", "critical"] = "info"

    # web app (see api/web/): the secret that signs session cookies (default: a random one
    # kept in <data-dir>/session-secret; set it when several API processes serve one site),
    # how long a sign-in lasts, and how many recordings a comparison may replay
    session_secret: str | None = Field(None, min_length=32)
    session_hours: float = Field(12.0, gt=0, le=24 * 30)
    max_compare_recordings: int = Field(500, gt=0)
    # POST …/versions/{version}/evaluate replays synchronously: at most this many samples
    max_evaluate_samples: int = Field(5_000_000, gt=0)

    @field_validator("database_url", "broker_url", "session_secret", "metrics_token",
                     mode="before")
    @classmethod
    def _blank_is_unset(cls, value: Any) -> Any:
        if isinstance(value, str) and not value.strip():
            return None
        return value.strip() if isinstance(value, str) else value

    @field_validator("artifacts_dir", mode="before")
    @classmethod
    def _blank_dir_is_unset(cls, value: Any) -> Any:
        if isinstance(value, str) and not value.strip():
            return None
        return value

    @field_validator("log_format", "log_level", mode="before")
    @classmethod
    def _lower_case(cls, value: Any) -> Any:
        return value.strip().lower() if isinstance(value, str) else value

    @field_validator("data_dir", mode="before")
    @classmethod
    def _data_dir_not_blank(cls, value: Any) -> Any:
        if value is None or (isinstance(value, str) and not value.strip()):
            raise ValueError("must name a directory (it is created if missing)")
        return value

    @field_validator("database_url")
    @classmethod
    def _supported_database(cls, value: str | None) -> str | None:
        if value is None:
            return None
        return normalise_database_url(value)

    @model_validator(mode="after")
    def _visibility_outlasts_units(self) -> ServiceSettings:
        # a message whose unit still runs must not come back from the broker's unacked set
        if self.visibility_timeout_s <= self.unit_time_limit_s:
            raise ValueError(
                f"{ENV_PREFIX}VISIBILITY_TIMEOUT_S={self.visibility_timeout_s:g} must exceed "
                f"{ENV_PREFIX}UNIT_TIME_LIMIT_S={self.unit_time_limit_s:g} (the hard time limit "
                "of a unit); otherwise the broker redelivers units that are still running")
        return self

    @model_validator(mode="after")
    def _dirs_are_not_files(self) -> ServiceSettings:
        for name in ("data_dir", "artifacts_dir"):
            path = getattr(self, name)
            if path is not None and path.expanduser().exists() and not path.expanduser().is_dir():
                raise ValueError(f"{ENV_PREFIX}{name.upper()}={path} exists and is not a directory")
        return self

    # -- effective values ------------------------------------------------------------------

    @property
    def data_path(self) -> Path:
        """The data directory as an absolute path (relative paths are taken from the cwd)."""
        return self.data_dir.expanduser().resolve()

    @property
    def sqlite_path(self) -> Path:
        """Where the embedded database lives when no database URL is set."""
        return self.data_path / SQLITE_FILE

    @property
    def effective_database_url(self) -> str:
        """The configured URL, or the embedded SQLite file ``<data_dir>/transient.db``."""
        if self.database_url is not None:
            return self.database_url
        return URL.create("sqlite", database=str(self.sqlite_path)).render_as_string(
            hide_password=False)

    @property
    def effective_artifacts_dir(self) -> Path:
        """The configured artifacts directory, or ``<data_dir>/artifacts``."""
        if self.artifacts_dir is not None:
            return self.artifacts_dir.expanduser().resolve()
        return self.data_path / "artifacts"

    @property
    def is_sqlite(self) -> bool:
        return self.effective_database_url.startswith("sqlite")

    @property
    def pool_size(self) -> int:
        """Processes of the embedded local pool (``TRANSIENT_WORKERS``, default: all cores)."""
        import os

        return self.workers or os.cpu_count() or 1

    @property
    def webhook_hosts(self) -> tuple[str, ...]:
        """``TRANSIENT_WEBHOOK_ALLOWED_HOSTS`` as lower-case host patterns (empty: any)."""
        return tuple(h.strip().lower() for h in self.webhook_allowed_hosts.split(",")
                     if h.strip())

    @property
    def is_embedded(self) -> bool:
        """No broker: jobs run on the local process pool (SPEC §6)."""
        return self.broker_url is None

    def ensure_dirs(self) -> None:
        """Create the data and artifacts directories (and the SQLite file's folder)."""
        self.effective_artifacts_dir.mkdir(parents=True, exist_ok=True)
        if self.database_url is None:
            self.data_path.mkdir(parents=True, exist_ok=True)


def normalise_database_url(value: str) -> str:
    """Check a database URL; ``postgresql://`` and ``postgres://`` get the psycopg 3 driver.

    Only SQLite (``sqlite:///path``) and PostgreSQL through psycopg 3
    (``postgresql+psycopg://``) are supported.
    """
    raw = value.strip()
    if raw.startswith("postgres://"):  # the Heroku / libpq spelling
        raw = "postgresql://" + raw[len("postgres://"):]
    try:
        url = make_url(raw)
    except ArgumentError:
        raise ValueError(
            f"{value!r} is not a database URL; expected sqlite:///PATH or "
            "postgresql+psycopg://USER@HOST/DB"
        ) from None
    if url.drivername in ("postgresql", "postgresql+psycopg"):
        url = url.set(drivername="postgresql+psycopg")
    elif url.drivername not in ("sqlite", "sqlite+pysqlite"):
        raise ValueError(
            f"unsupported database {url.drivername!r}; use sqlite:///PATH or "
            "postgresql+psycopg://USER@HOST/DB (psycopg 3)"
        )
    return url.render_as_string(hide_password=False)


def load_settings(**overrides: Any) -> ServiceSettings:
    """Settings from the environment, with non-``None`` ``overrides`` (CLI options) on top.

    Raises :class:`SettingsError` with one line per problem, naming the variable.
    """
    given = {k: v for k, v in overrides.items() if v is not None}
    try:
        return ServiceSettings(**given)
    except ValidationError as exc:
        lines = []
        for err in exc.errors():
            field = ".".join(str(p) for p in err["loc"]) or "settings"
            name = f"{ENV_PREFIX}{field.upper()}" if err["loc"] else "settings"
            message = err["msg"].removeprefix("Value error, ")
            lines.append(f"{name}: {message}")
        raise SettingsError("invalid settings: " + "; ".join(lines)) from None
