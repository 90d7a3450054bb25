"""The manifest fields of a released detector beyond the runtime's own (SPEC §4): model
name and version, validation and test metrics and the split, how to replay it, measured
latency, provenance."""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version
from typing import Any

from .preparation import PreparedData


def package_version() -> str:
    try:
        return version("transient")
    except PackageNotFoundError:
        return "unknown"


def release_manifest(result: dict[str, Any], data: PreparedData, *, created_at: str,
                     recordings: list[str], dataset_id: str, job_id: str | None = None,
                     model: dict[str, Any] | None = None,
                     latency: dict[str, Any] | None = None) -> dict[str, Any]:
    """``result`` is the job result (SPEC §5); ``recordings`` the sha256 of every recording
    the job used; ``model`` ``{name, version}`` once registered; ``latency`` the measured
    per-sample latency of ``Detector.push`` on the machine that built the bundle."""
    settings, selected = data.settings, result["selected"]
    manifest = {
        "validation": selected["validation"],
        "test": selected.get("test"),
        "split": result.get("split"),
        "threshold_baseline": selected["threshold_baseline"],
        "replay": {"label": data.label, "mode": settings.replay,
                   "tolerance": settings.label_tolerance, "max_delay": settings.max_delay,
                   "refractory": settings.refractory, "arming_s": settings.arming_s,
                   "threshold_horizon_s": settings.threshold_horizon_s},
        "provenance": {
            "job_id": job_id,
            "dataset_id": dataset_id,
            "dataset": data.dataset.name,
            "recordings": list(recordings),
            "prepared_digest": data.digest,
            "config": result["spec"],
            "selected": {k: selected[k] for k in ("kind", "initial", "channels", "npre",
                                                  "npost", "params") if k in selected},
            "package_version": package_version(),
        },
        "created_at": created_at,
    }
    if model is not None:
        manifest["model"] = dict(model)
    if latency is not None:
        manifest["latency"] = dict(latency)
    return manifest
