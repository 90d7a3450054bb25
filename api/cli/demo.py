"""``transient demo``: the whole flow over HTTP on the embedded default, in about a minute.

Starts ``transient serve`` on a free port with ``--data-dir`` (or uses the service at
``--url`` with its key), simulates the snap dataset, creates a dataset and imports it,
submits a ``quick`` job and shows its progress, downloads the registered bundle and the
report, and runs the bundle — with the bundle alone — on a recording of a part the job
never saw, against the threshold baseline.
"""

from __future__ import annotations

import argparse
import io
import socket
import subprocess
import sys
import tempfile
import time
import zipfile
from datetime import UTC, datetime
from pathlib import Path

from rich.console import Console

FINAL = ("succeeded", "failed", "cancelled")


def register(commands: argparse._SubParsersAction) -> None:
    p = commands.add_parser("demo", help="the whole flow over HTTP on the embedded default",
                            description=__doc__.splitlines()[0])
    p.add_argument("--data-dir", type=Path, default=Path("transient-demo"),
                   help="the demo service's data directory, also where outputs go")
    p.add_argument("--url", help="use this running service instead of starting one")
    p.add_argument("--key-file", type=Path, help="its API key (default: DATA_DIR/api-key)")
    p.add_argument("--profile", default="quick", choices=("quick", "standard", "paper"))
    p.set_defaults(handler=run)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_service(data_dir: Path, console: Console) -> tuple[str, subprocess.Popen]:
    """``transient serve`` on a free port; returns its URL once /healthz answers."""
    import httpx

    port = _free_port()
    log = (data_dir / "serve.log").open("w")
    process = subprocess.Popen([sys.executable, "-m", "api.cli", "serve", "--port", str(port),
                                "--data-dir", str(data_dir)], stdout=log, stderr=log)
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        if process.poll() is not None:
            raise RuntimeError(f"the service exited; see {data_dir / 'serve.log'}")
        try:
            if httpx.get(f"{url}/healthz", timeout=1).status_code == 200:
                console.print(f"[bold]1.[/] started the service at {url} "
                              f"(data in {data_dir}, log in {data_dir / 'serve.log'})")
                return url, process
        except httpx.TransportError:
            time.sleep(0.2)
    process.kill()
    raise RuntimeError("the service did not answer within 60 s")


def _check(answer, status: int):
    if answer.status_code != status:
        raise RuntimeError(f"{answer.request.method} {answer.request.url.path} answered "
                           f"{answer.status_code}: {answer.text[:500]}")
    return answer


def simulated(directory: Path) -> tuple[bytes, Path]:
    """The snap dataset as a zip of the folder format, and one held-out recording (a part
    of its own, another seed) in a folder with its labels.json."""
    from core.recordings.folder import write_folder
    from core.simulation import simulate

    folder = write_folder(simulate("snap", seed=0), directory / "snap")
    held_out = write_folder(simulate("snap", parts=1, per_part=1, seed=2026), directory /
                            "held-out")
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as archive:
        for path in sorted(folder.iterdir()):
            archive.write(path, path.name)
    return buffer.getvalue(), next(held_out.glob("*.csv"))


def follow(client, job_id: str, console: Console) -> dict:
    """Poll the job, drawing one progress bar per stage, until it ends."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

    with Progress(TextColumn("   {task.description:<12}"), BarColumn(), MofNCompleteColumn(),
                  console=console) as bar:
        tasks: dict[str, int] = {}
        while True:
            job = _check(client.get(f"/v1/jobs/{job_id}"), 200).json()
            p = job["progress"]
            if p["stage"] not in tasks:
                for task in tasks.values():  # earlier stages are complete
                    bar.update(task, completed=bar.tasks[task].total)
                tasks[p["stage"]] = bar.add_task(p["stage"], total=max(p["total"], 1))
            bar.update(tasks[p["stage"]], completed=p["done"], total=max(p["total"], 1))
            if job["status"] in FINAL:
                return job
            time.sleep(0.3)


def run(args: argparse.Namespace) -> int:
    import httpx

    from core.bundle import read_bundle
    from core.detection import detect_recording
    from core.recordings import load_recording

    from . import UserError
    from .detect import listed_events
    from .render import print_selected

    console = Console()
    data_dir = args.data_dir.resolve()
    data_dir.mkdir(parents=True, exist_ok=True)
    out = data_dir / "out"
    out.mkdir(exist_ok=True)
    process = None
    started = time.monotonic()
    try:
        if args.url:
            url = args.url.rstrip("/")
            console.print(f"[bold]1.[/] using the service at {url}")
        else:
            url, process = start_service(data_dir, console)
        key_file = args.key_file or data_dir / "api-key"
        try:
            key = key_file.read_text().strip()
        except OSError as exc:
            raise UserError(f"no API key at {key_file}: {exc}") from None
        client = httpx.Client(base_url=url, timeout=120,
                              headers={"Authorization": f"Bearer {key}"})
        with tempfile.TemporaryDirectory(prefix="transient-demo-") as scratch:
            archive, held_out = simulated(Path(scratch))
            stamp = datetime.now(UTC).strftime("%Y%m%d-%H%M%S")
            dataset = _check(client.post("/v1/datasets", json={"name": f"snap-{stamp}"}),
                             201).json()
            imported = _check(client.post(f"/v1/datasets/{dataset['id']}/import",
                                          files={"file": ("snap.zip", archive,
                                                          "application/zip")}), 201).json()
            console.print(f"[bold]2.[/] simulated the snap motion and imported "
                          f"{imported['created']} recordings into dataset {dataset['name']}")
            job = _check(client.post("/v1/jobs", json={
                "dataset_id": dataset["id"], "event": "snap", "profile": args.profile,
                "model_name": "snap-demo"}), 202).json()
            console.print(f"[bold]3.[/] submitted a {args.profile} search: job {job['id']}")
            job = follow(client, job["id"], console)
            if job["status"] != "succeeded":
                raise UserError(f"the job {job['status']}: {job['error']}")
            result = _check(client.get(f"/v1/jobs/{job['id']}/results"), 200).json()
            model = result["model"]
            print_selected(result["selected"], console)
            bundle = out / f"{model['name']}-v{model['version']}.zip"
            path = f"/v1/models/{model['name']}/versions/{model['version']}"
            bundle.write_bytes(_check(client.get(f"{path}/bundle"), 200).content)
            report = out / f"report-{job['id']}.html"
            report.write_bytes(_check(client.get(f"/v1/jobs/{job['id']}/report"), 200).content)
            console.print(f"[bold]4.[/] registered {model['name']} version {model['version']};"
                          f" bundle {bundle}, report {report}")
            detector, manifest = read_bundle(bundle)
            recording = load_recording(held_out, file=held_out.name, group="held-out",
                                       events=listed_events(held_out),
                                       sample_rate_hz=detector.sample_rate_hz)
            found = detect_recording(detector, manifest, recording)
        _print_held_out(found, recording, console)
        _print_validation(result["selected"], console)
    except (httpx.HTTPError, RuntimeError) as exc:
        raise UserError(str(exc)) from None
    finally:
        if process is not None:
            process.terminate()
            process.wait(30)
    console.print(f"done in {time.monotonic() - started:.0f} s")
    return 0


def _print_validation(selected: dict, console: Console) -> None:
    s, b = selected["validation"]["stream"], selected.get("threshold_baseline") or {}
    if s["delay_ms_median"] is None or b.get("delay_ms_median") is None:
        return
    console.print(f"[bold]6.[/] on the job's {s['recordings']} validation recordings the "
                  f"detector fired {s['delay_ms_median']:.0f} ms after the event (median), "
                  f"the threshold baseline {b['delay_ms_median']:.0f} ms: "
                  f"{b['saved_ms_median']:.0f} ms earlier")


def _print_held_out(found: dict, recording, console: Console) -> None:
    event = int(recording.event_indices("snap")[0])
    rate = recording.sample_rate_hz
    console.print(f"[bold]5.[/] the bundle alone (numpy) on a part the job never saw: event "
                  f"at sample {event} (t = {event / rate:.3f} s)")
    fired = found["detections"]
    if fired:
        first = fired[0]["index"]
        console.print(f"   the detector fired at sample {first}: "
                      f"{(first - event) * 1000 / rate:.0f} ms after the event")
    else:
        console.print("   the detector did not fire")
    b = found.get("threshold_baseline")
    if b and b["delay_ms_median"] is not None:
        saved = b["saved_ms_median"]
        console.print(f"   the threshold baseline ({b['channel']}) fired "
                      f"{b['delay_ms_median']:.0f} ms after the event"
                      + (f": the detector was {saved:.0f} ms earlier" if saved is not None
                         else ""))
    elif b:
        console.print(f"   the threshold baseline ({b['channel']}) missed the event")
