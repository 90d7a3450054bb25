"""Files a finished job writes: the bundle (SPEC §4) and the HTML report."""

from __future__ import annotations

from datetime import UTC, datetime
from pathlib import Path

from rich.console import Console

from core.preparation import PreparedData


def file_sha256s(directory: Path, data: PreparedData) -> list[str]:
    """The sha256 of every recording file of a folder dataset (sorted)."""
    import hashlib

    return sorted(hashlib.file_digest((directory / r.name).open("rb"), "sha256").hexdigest()
                  for r in data.dataset)


def write_outputs(result: dict, history: dict, data: PreparedData, *, bundle: Path | None,
                  report: Path | None, console: Console, directory: Path) -> None:
    import numpy as np

    from core.bundle import write_bundle
    from core.search import detector_from_record

    final = history["final"]["final"]
    detector = detector_from_record(final)
    if bundle:
        from core.release import release_manifest
        from core.runtime import measure_latency

        manifest = release_manifest(
            result, data, created_at=datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
            recordings=file_sha256s(directory, data), dataset_id=data.dataset.name,
            latency=measure_latency(detector))
        write_bundle(detector, bundle, manifest=manifest,
                     test_windows=np.asarray(final["test_windows"]))
        console.print(f"bundle written to {bundle}")
    if report:
        from core.report import job_report

        report.write_text(job_report(result, final, data))
        console.print(f"report written to {report}")
