"""Files a finished job writes: the bundle (SPEC §4) and the HTML report."""

from __future__ import annotations

from datetime import UTC, datetime
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

from rich.console import Console

from core.preparation import PreparedData


def package_version() -> str:
    try:
        return version("transient")
    except PackageNotFoundError:
        return "unknown"


def bundle_manifest(result: dict, data: PreparedData) -> dict:
    """Manifest fields beyond the runtime's: metrics, provenance, creation time."""
    return {
        "validation": result["selected"]["validation"],
        "threshold_baseline": result["selected"]["threshold_baseline"],
        "provenance": {
            "prepared_digest": data.digest,
            "dataset": data.dataset.name,
            "recordings": [r.name for r in data.dataset],
            "config": result["spec"],
            "package_version": package_version(),
        },
        "created_at": datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
    }


def write_outputs(result: dict, history: dict, data: PreparedData, *, bundle: Path | None,
                  report: Path | None, console: Console) -> None:
    import numpy as np

    from core.bundle import write_bundle
    from core.search import detector_from_record

    final = history["final"]["final"]
    detector = detector_from_record(final)
    if bundle:
        write_bundle(detector, bundle, manifest=bundle_manifest(result, data),
                     test_windows=np.asarray(final["test_windows"]))
        console.print(f"bundle written to {bundle}")
    if report:
        from core.report import job_report

        report.write_text(job_report(result, final, data))
        console.print(f"report written to {report}")
