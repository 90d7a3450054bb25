"""The Python client of the Transient service (SPEC §5), the one the remote commands use.

    from api.client import ApiError, Client

    with Client.from_env() as client:          # TRANSIENT_URL, TRANSIENT_API_KEY
        dataset = client.ensure_dataset("snap")
        client.import_folder(dataset.id, "snap-data")
        job = client.submit_job(dataset.id, "snap", profile="quick")
        job = client.wait(job.id)
        model = client.job_result(job.id)["model"]
        client.download_bundle(model["name"], model["version"], "snap.zip")

Every method follows one route of the OpenAPI document and returns the service's own
response models (``api.*.schemas``); an error answer raises :class:`ApiError` with the
problem's ``status``, ``title``, ``detail`` and ``field``. Files stream both ways;
requests are retried only where that is safe (``api.client.http``).
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from api.datasets.schemas import (
    DatasetOut,
    ImportOut,
    RecordingOut,
    SamplesOut,
    SuggestionsOut,
)
from api.jobs.schemas import JobOut
from api.keys_schemas import KeyOut
from api.models.schemas import AliasOut, DetectOut, EvaluateOut, ModelOut, VersionOut
from api.webhooks.schemas import DeliveryOut, SecretOut

from .folder import import_folder
from .http import ApiError, CorruptDownload, Http, Progress, ProgressFile

__all__ = ["FINAL", "ApiError", "Client", "CorruptDownload", "default_key", "default_url"]

#: a job in one of these statuses has ended
FINAL = ("succeeded", "failed", "cancelled")
DEFAULT_URL = "http://127.0.0.1:8000"


def default_url() -> str:
    """``TRANSIENT_URL``, or the address ``transient serve`` listens on by default."""
    return os.environ.get("TRANSIENT_URL", "").strip() or DEFAULT_URL


def default_key(key_file: Path | None = None) -> str | None:
    """The API key: from ``key_file`` if given, else ``TRANSIENT_API_KEY``, else the key
    file an embedded ``transient serve`` wrote (``$TRANSIENT_DATA_DIR/api-key``, by
    default ``./transient-data/api-key``) if there is one."""
    if key_file is not None:
        return Path(key_file).read_text().strip()
    key = os.environ.get("TRANSIENT_API_KEY", "").strip()
    if key:
        return key
    embedded = Path(os.environ.get("TRANSIENT_DATA_DIR") or "transient-data") / "api-key"
    return embedded.read_text().strip() if embedded.is_file() else None


class Client:
    """A session with one service; use it as a context manager (or call :meth:`close`).

    ``retries`` more attempts are made where safe, ``backoff_s`` apart (doubling);
    ``timeout`` bounds each request's connect/read/write (seconds)."""

    def __init__(self, url: str, key: str | None, *, timeout: float = 120.0,
                 retries: int = 3, backoff_s: float = 0.5, transport: Any = None) -> None:
        self.url = url.rstrip("/")
        self.http = Http(self.url, key, timeout=timeout, retries=retries,
                         backoff_s=backoff_s, transport=transport)

    @classmethod
    def from_env(cls, url: str | None = None, key_file: Path | None = None,
                 **options: Any) -> Client:
        """A client of ``url`` (default :func:`default_url`) with the key of
        :func:`default_key`."""
        return cls(url or default_url(), default_key(key_file), **options)

    def __enter__(self) -> Client:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self.http.close()

    def _json(self, method: str, path: str, *, expect: tuple[int, ...] = (200,),
              **kwargs: Any) -> Any:
        return self.http.request(method, path, expect=expect, **kwargs).json()

    # -- health -------------------------------------------------------------------------
    def health(self) -> dict:
        """``GET /healthz``: the process is up."""
        return self._json("GET", "/healthz")

    # -- datasets and recordings --------------------------------------------------------
    def create_dataset(self, name: str, channels: list[str] | None = None,
                       sample_rate_hz: float | None = None) -> DatasetOut:
        body = {"name": name, "channels": channels, "sample_rate_hz": sample_rate_hz}
        return DatasetOut.model_validate(self._json(
            "POST", "/v1/datasets", json={k: v for k, v in body.items() if v is not None},
            expect=(201,)))

    def datasets(self) -> list[DatasetOut]:
        return [DatasetOut.model_validate(d) for d in self._json("GET", "/v1/datasets")]

    def dataset(self, dataset_id: str) -> DatasetOut:
        return DatasetOut.model_validate(self._json("GET", f"/v1/datasets/{dataset_id}"))

    def find_dataset(self, name_or_id: str) -> DatasetOut | None:
        """The workspace's dataset of that name (or id), or None."""
        return next((d for d in self.datasets() if name_or_id in (d.name, d.id)), None)

    def delete_dataset(self, dataset_id: str) -> None:
        """``DELETE /v1/datasets/{id}`` (409 while a queued or running job uses it)."""
        self.http.request("DELETE", f"/v1/datasets/{dataset_id}", expect=(204,))

    def export_dataset(self, dataset_id: str, out: str | Path) -> Path:
        """Save the dataset as a zip of the folder format (``…/export``) to ``out``."""
        self.http.download(f"/v1/datasets/{dataset_id}/export", Path(out))
        return Path(out)

    def ensure_dataset(self, name: str) -> DatasetOut:
        """The dataset of that name, created if there is none."""
        found = self.find_dataset(name)
        return found if found is not None else self.create_dataset(name)

    def upload_recording(self, dataset_id: str, path: str | Path, *, group: str,
                         events: list[dict] | None = None, topic: str | None = None,
                         fields: dict[str, str] | None = None,
                         progress: Progress | None = None) -> tuple[RecordingOut, bool]:
        """Upload one recording file (streamed); returns it and whether it is new (the
        same bytes again answer the recording stored the first time). ``fields`` are
        further form fields (e.g. ``time_column``, ``channel_map``)."""
        data = {"group": group, **(fields or {})}
        if events is not None:
            data["events"] = json.dumps(events)
        if topic is not None:
            data["topic"] = topic
        path = Path(path)
        with path.open("rb") as handle:
            response = self.http.request(
                "POST", f"/v1/datasets/{dataset_id}/recordings", idempotent=True,
                expect=(200, 201), data=data,
                files={"file": (path.name, ProgressFile(handle, progress),
                                "application/octet-stream")})
        return RecordingOut.model_validate(response.json()), response.status_code == 201

    def import_archive(self, dataset_id: str, path: str | Path, *,
                       progress: Progress | None = None) -> ImportOut:
        """Import a zip of the folder format (streamed; all or nothing)."""
        path = Path(path)
        with path.open("rb") as handle:
            response = self.http.request(
                "POST", f"/v1/datasets/{dataset_id}/import", idempotent=True,
                expect=(201,), files={"file": (path.name, ProgressFile(handle, progress),
                                               "application/zip")})
        return ImportOut.model_validate(response.json())

    def import_folder(self, dataset_id: str, folder: str | Path, *,
                      progress: Callable[[str, int, int], None] | None = None,
                      batch_bytes: int | None = None) -> ImportOut:
        """Import a folder of the folder format (``labels.json`` and its files), zipped
        in batches (:func:`api.client.folder.import_folder`)."""
        return import_folder(self, dataset_id, Path(folder), progress=progress,
                             batch_bytes=batch_bytes)

    def recordings(self, dataset_id: str) -> list[RecordingOut]:
        """Every recording of the dataset, in upload order, page after page (the
        ``X-Next-Cursor`` header names the next page's ``cursor``)."""
        out: list[RecordingOut] = []
        params: dict[str, str] = {}
        while True:
            page = self.http.request("GET", f"/v1/datasets/{dataset_id}/recordings",
                                     params=params)
            out.extend(RecordingOut.model_validate(r) for r in page.json())
            cursor = page.headers.get("x-next-cursor")
            if not cursor:
                return out
            params = {"cursor": cursor}

    def recording(self, recording_id: str) -> RecordingOut:
        return RecordingOut.model_validate(self._json("GET", f"/v1/recordings/{recording_id}"))

    def relabel(self, recording_id: str, *, group: str | None = None,
                events: list[dict] | None = None,
                attributes: dict | None = None) -> RecordingOut:
        """``PATCH /v1/recordings/{id}``: new labels, checked exactly as on upload."""
        body = {k: v for k, v in (("group", group), ("events", events),
                                  ("attributes", attributes)) if v is not None}
        return RecordingOut.model_validate(self._json(
            "PATCH", f"/v1/recordings/{recording_id}", json=body))

    def recording_data(self, recording_id: str, *, start: int = 0, stop: int | None = None,
                       max_points: int = 4000, channels: list[str] | None = None,
                       ) -> SamplesOut:
        """Samples of ``[start, stop)`` for a viewer (min/max per bucket beyond
        ``max_points``)."""
        params: dict[str, Any] = {"start": start, "max_points": max_points}
        if stop is not None:
            params["stop"] = stop
        if channels:
            params["channels"] = ",".join(channels)
        return SamplesOut.model_validate(self._json(
            "GET", f"/v1/recordings/{recording_id}/data", params=params))

    def suggestions(self, recording_id: str, label: str, limit: int = 10) -> SuggestionsOut:
        """Suggested event indices of ``label`` (change points), strongest first."""
        return SuggestionsOut.model_validate(self._json(
            "GET", f"/v1/recordings/{recording_id}/suggestions",
            params={"label": label, "limit": limit}))

    def delete_recording(self, recording_id: str) -> None:
        self.http.request("DELETE", f"/v1/recordings/{recording_id}", expect=(204,))

    # -- jobs ---------------------------------------------------------------------------
    def submit_job(self, dataset_id: str, event: str, *, procedure: str = "staged",
                   profile: str = "standard", model_name: str | None = None, seed: int = 0,
                   settings: dict | None = None, stage_settings: dict | None = None,
                   notify_url: str | None = None) -> JobOut:
        """``POST /v1/jobs`` (never retried: a second attempt would be a second job)."""
        body = {"dataset_id": dataset_id, "event": event, "procedure": procedure,
                "profile": profile, "model_name": model_name, "seed": seed,
                "settings": settings or {}, "stage_settings": stage_settings or {},
                "notify_url": notify_url}
        return JobOut.model_validate(self._json(
            "POST", "/v1/jobs", json={k: v for k, v in body.items() if v is not None},
            expect=(202,)))

    def jobs(self, status: str | None = None) -> list[JobOut]:
        params = {"status": status} if status else None
        return [JobOut.model_validate(j) for j in self._json("GET", "/v1/jobs", params=params)]

    def job(self, job_id: str) -> JobOut:
        return JobOut.model_validate(self._json("GET", f"/v1/jobs/{job_id}"))

    def cancel_job(self, job_id: str) -> JobOut:
        """Cancel a queued or running job (409 once it has ended). Retried: cancelling
        twice is cancelling once."""
        return JobOut.model_validate(self._json("POST", f"/v1/jobs/{job_id}/cancel",
                                                idempotent=True))

    def delete_job(self, job_id: str) -> None:
        """``DELETE /v1/jobs/{id}``: a finished job (409 while it runs)."""
        self.http.request("DELETE", f"/v1/jobs/{job_id}", expect=(204,))

    def wait(self, job_id: str, *, poll_s: float = 1.0, timeout_s: float | None = None,
             on_progress: Callable[[JobOut], None] | None = None) -> JobOut:
        """Poll the job until it ends (or ``timeout_s`` passes: TimeoutError); calls
        ``on_progress`` with each view."""
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        while True:
            job = self.job(job_id)
            if on_progress is not None:
                on_progress(job)
            if job.status in FINAL:
                return job
            if deadline is not None and time.monotonic() > deadline:
                raise TimeoutError(f"job {job_id} is still {job.status} after {timeout_s} s")
            time.sleep(poll_s)

    def job_result(self, job_id: str) -> dict:
        """The job result (SPEC §5): ``stages``, ``split``, ``warnings``, ``selected``,
        ``model``."""
        return self._json("GET", f"/v1/jobs/{job_id}/results")

    def job_report(self, job_id: str, out: str | Path) -> Path:
        """Save the job's HTML report to ``out``."""
        self.http.download(f"/v1/jobs/{job_id}/report", Path(out))
        return Path(out)

    # -- models -------------------------------------------------------------------------
    def models(self) -> list[ModelOut]:
        return [ModelOut.model_validate(m) for m in self._json("GET", "/v1/models")]

    def versions(self, name: str) -> list[VersionOut]:
        """Every version of the model, newest first."""
        return [VersionOut.model_validate(v)
                for v in self._json("GET", f"/v1/models/{name}/versions")]

    def version(self, name: str, version: int | str) -> VersionOut:
        """One version, by number or alias."""
        return VersionOut.model_validate(self._json("GET",
                                                    f"/v1/models/{name}/versions/{version}"))

    def set_alias(self, name: str, alias: str, version: int) -> AliasOut:
        return AliasOut.model_validate(self._json("PUT", f"/v1/models/{name}/aliases/{alias}",
                                                  json={"version": version}))

    def rethreshold(self, name: str, version: int | str, *, threshold: float | None = None,
                    max_false_alarms_per_hour: float | None = None) -> VersionOut:
        """``POST …/versions/{version}/threshold``: a new version at ``threshold``, or at the
        validation curve's point meeting ``max_false_alarms_per_hour`` (give exactly one)."""
        body = {k: v for k, v in (("threshold", threshold),
                                  ("max_false_alarms_per_hour", max_false_alarms_per_hour))
                if v is not None}
        return VersionOut.model_validate(self._json(
            "POST", f"/v1/models/{name}/versions/{version}/threshold", json=body,
            expect=(201,)))

    def delete_alias(self, name: str, alias: str) -> None:
        self.http.request("DELETE", f"/v1/models/{name}/aliases/{alias}", expect=(204,))

    def delete_version(self, name: str, version: int) -> None:
        """``DELETE …/versions/{version}`` (409 while an alias points at it)."""
        self.http.request("DELETE", f"/v1/models/{name}/versions/{version}", expect=(204,))

    def download_bundle(self, name: str, version: int | str | None, out: str | Path, *,
                        progress: Progress | None = None) -> Path:
        """Save a version's bundle (by number or alias; None: the newest) to ``out``;
        its bytes are checked against the ETag (their sha256)."""
        if version is None:
            newest = self.versions(name)
            if not newest:
                raise ApiError(404, "Not found", f"model {name!r} has no version")
            version = newest[0].version
        self.http.download(f"/v1/models/{name}/versions/{version}/bundle", Path(out),
                           progress=progress)
        return Path(out)

    def detect(self, name: str, version: int | str, path: str | Path, *,
               events: list[dict] | None = None, topic: str | None = None) -> DetectOut:
        """Run a version on a recording file on the server (nothing is stored)."""
        data = {k: v for k, v in (("events", json.dumps(events) if events is not None
                                   else None), ("topic", topic)) if v is not None}
        path = Path(path)
        with path.open("rb") as handle:
            response = self.http.request(
                "POST", f"/v1/models/{name}/versions/{version}/detect", idempotent=True,
                data=data, files={"file": (path.name, handle, "application/octet-stream")})
        return DetectOut.model_validate(response.json())

    def evaluate(self, name: str, version: int | str, dataset_id: str,
                 groups: list[str] | None = None) -> EvaluateOut:
        """Replay a version over a stored dataset (only ``groups`` when given) on the server:
        per recording and total hits, misses, false alarms and delays (nothing is stored)."""
        body: dict[str, Any] = {"dataset_id": dataset_id}
        if groups is not None:
            body["groups"] = list(groups)
        return EvaluateOut.model_validate(self._json(
            "POST", f"/v1/models/{name}/versions/{version}/evaluate", json=body,
            idempotent=True))

    # -- keys ---------------------------------------------------------------------------
    def list_keys(self) -> list[KeyOut]:
        """The workspace's API keys (prefixes and dates; never a secret)."""
        return [KeyOut.model_validate(k) for k in self._json("GET", "/v1/keys")]

    def create_key(self) -> KeyOut:
        """A new key of the workspace; ``.key`` holds it, the only time it is shown."""
        return KeyOut.model_validate(self._json("POST", "/v1/keys", expect=(201,)))

    def revoke_key(self, prefix: str) -> None:
        """Revoke one of the workspace's keys by its prefix: it answers 401 from now on."""
        self.http.request("DELETE", f"/v1/keys/{prefix}", expect=(204,))

    # -- webhooks -----------------------------------------------------------------------
    def rotate_webhook_secret(self) -> SecretOut:
        """Create or replace the workspace's webhook secret; the answer holds it (once)."""
        return SecretOut.model_validate(self._json("POST", "/v1/webhooks/secret",
                                                   expect=(201,)))

    def webhook_deliveries(self, job_id: str | None = None) -> list[DeliveryOut]:
        params = {"job_id": job_id} if job_id else None
        return [DeliveryOut.model_validate(d)
                for d in self._json("GET", "/v1/webhooks/deliveries", params=params)]
