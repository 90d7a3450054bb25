"""``transient demo``: the whole flow over HTTP on the embedded default, in about a minute.

Starts ``transient serve`` on a free port with ``--data-dir`` (or uses the service at
``--url`` with its key), simulates the snap dataset, creates a dataset and imports it,
submits a ``quick`` job and shows its progress, downloads the registered bundle and the
report, and runs the bundle — with the bundle alone — on a recording of a part the job
never saw, against the threshold baseline.
"""

from __future__ import annotations

import argparse
import socket
import subprocess
import sys
import tempfile
import time
from datetime import UTC, datetime
from pathlib import Path

from rich.console import Console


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


def simulated(directory: Path) -> tuple[Path, Path]:
    """The snap dataset in the folder format, and one held-out recording (a part of its
    own, another seed) in a folder with its labels.json."""
    from core.recordings.folder import write_folder
    from core.simulation import simulate

    folder = write_folder(simulate("snap", seed=0), directory / "snap")
    held_out = write_folder(simulate("snap", parts=1, per_part=1, seed=2026), directory /
                            "held-out")
    return folder, next(held_out.glob("*.csv"))


def run(args: argparse.Namespace) -> int:
    """The flow of the remote commands, through the same client (``api.client``)."""
    import httpx

    from api.client import ApiError, Client

    from . import UserError
    from .jobs import follow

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
        with Client(url, key) as client, \
                tempfile.TemporaryDirectory(prefix="transient-demo-") as scratch:
            folder, held_out = simulated(Path(scratch))
            stamp = datetime.now(UTC).strftime("%Y%m%d-%H%M%S")
            dataset = client.create_dataset(f"snap-{stamp}")
            imported = client.import_folder(dataset.id, folder)
            console.print(f"[bold]2.[/] simulated the snap motion and imported "
                          f"{imported.created} recordings into dataset {dataset.name}")
            job = client.submit_job(dataset.id, "snap", profile=args.profile,
                                    model_name="snap-demo")
            console.print(f"[bold]3.[/] submitted a {args.profile} search: job {job.id}")
            job = follow(client, job.id, console)
            if job.status != "succeeded":
                raise UserError(f"the job {job.status}: {job.error}")
            result = client.job_result(job.id)
            model = result["model"]
            bundle = client.download_bundle(model["name"], model["version"],
                                            out / f"{model['name']}-v{model['version']}.zip")
            report = client.job_report(job.id, out / f"report-{job.id}.html")
            _print_outcome(result, model, bundle, report, held_out, console)
    except (ApiError, httpx.HTTPError, RuntimeError) as exc:
        raise UserError(str(exc)) from None
    finally:
        if process is not None:
            process.terminate()
            process.wait(30)
    console.print(f"done in {time.monotonic() - started:.0f} s")
    return 0


def _print_outcome(result: dict, model: dict, bundle: Path, report: Path, held_out: Path,
                   console: Console) -> None:
    """The selected detector, then the bundle alone on the held-out part (numpy only)."""
    from core.bundle import read_bundle
    from core.detection import detect_recording
    from core.recordings import load_recording

    from .detect import listed_events
    from .render import print_selected

    print_selected(result["selected"], console)
    console.print(f"[bold]4.[/] registered {model['name']} version {model['version']};"
                  f" bundle {bundle}, report {report}")
    detector, manifest = read_bundle(bundle)
    recording = load_recording(held_out, file=held_out.name, group="held-out",
                               events=listed_events(held_out),
                               sample_rate_hz=detector.sample_rate_hz)
    _print_held_out(detect_recording(detector, manifest, recording), recording, console)
    _print_validation(result["selected"], console)


def _print_validation(selected: dict, console: Console) -> None:
    s, b = selected["validation"]["stream"], selected.get("threshold_baseline") or {}
    if s["delay_ms_median"] is None:
        return
    events = s["hits"] + s["misses"]
    text = (f"[bold]6.[/] on the job's {s['recordings']} validation recordings the detector "
            f"caught {s['hits']} of {events} events with {s['false_alarms']} false alarms, "
            f"{s['delay_ms_median']:.0f} ms after the event (median)")
    if b.get("delay_ms_median") is not None:
        text += (f"; the threshold baseline caught {b['hits']} with {b['false_alarms']} "
                 f"false alarms, {b['delay_ms_median']:.0f} ms after: "
                 f"{b['saved_ms_median']:.0f} ms earlier")
    console.print(text)
    test = (selected.get("test") or {}).get("stream")
    if test:
        console.print(f"   on its {test['recordings']} test recordings (groups no choice of the "
                      f"search saw): {test['hits']} of {test['hits'] + test['misses']} events, "
                      f"{test['false_alarms']} false alarms")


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
