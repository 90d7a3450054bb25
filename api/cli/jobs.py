"""``transient jobs submit | list | show | cancel | report | result``: training jobs on the
service (``--url``/``--key-file`` or ``TRANSIENT_URL``/``TRANSIENT_API_KEY``)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from rich.console import Console
from rich.table import Table

from .remote import add_connection, connect, remote


def register(commands: argparse._SubParsersAction) -> None:
    p = commands.add_parser("jobs", help="training jobs on the service",
                            description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="jobs_command", required=True, metavar="SUBCOMMAND")

    s = sub.add_parser("submit", help="submit a search over a dataset")
    s.add_argument("--dataset", required=True, help="the dataset's name (or id)")
    s.add_argument("--event", required=True, help="the event label to detect, e.g. snap")
    s.add_argument("--procedure", choices=("staged", "rnn"), default="staged")
    s.add_argument("--profile", choices=("quick", "standard", "paper"), default="standard")
    s.add_argument("--model-name", help="register the detector under this name "
                                        "(default: the event label)")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--settings", type=json.loads, default=None, metavar="JSON",
                   help='settings over the profile\'s, e.g. \'{"cost_fn": 5}\'')
    s.add_argument("--stage-settings", type=json.loads, default=None, metavar="JSON")
    s.add_argument("--notify-url", help="POST {job_id, status, model} there when it ends")
    s.add_argument("--wait", action="store_true",
                   help="follow it with a progress bar per stage until it ends")
    s.add_argument("--json", type=Path, dest="json_out",
                   help="with --wait: write the job result there")
    s.set_defaults(handler=submit)

    ls = sub.add_parser("list", help="the workspace's jobs, newest first")
    ls.add_argument("--status", choices=("queued", "running", "succeeded", "failed",
                                         "cancelled"))
    ls.set_defaults(handler=list_jobs)
    for name, handler, text in (("show", show, "a job's status and progress (JSON)"),
                                ("cancel", cancel, "cancel a queued or running job")):
        c = sub.add_parser(name, help=text)
        c.add_argument("job_id", metavar="ID")
        c.set_defaults(handler=handler)
    r = sub.add_parser("report", help="save a finished job's HTML report")
    r.add_argument("job_id", metavar="ID")
    r.add_argument("--out", type=Path, default=Path("report.html"))
    r.set_defaults(handler=report)
    res = sub.add_parser("result", help="a finished job's result (JSON, SPEC §5)")
    res.add_argument("job_id", metavar="ID")
    res.add_argument("--out", type=Path, help="write it there instead of printing it")
    res.set_defaults(handler=result)
    for parser in sub.choices.values():
        add_connection(parser)


def follow(client, job_id: str, console: Console):
    """Poll the job with a progress bar per stage (the service's ETA) until it ends."""
    from .progress import JobBars

    with JobBars(console) as bars:
        return client.wait(job_id, poll_s=0.5, on_progress=bars.update)


@remote
def submit(args: argparse.Namespace) -> int:
    from . import UserError
    from .render import print_selected

    console = Console()
    with connect(args) as client:
        dataset = client.find_dataset(args.dataset)
        if dataset is None:
            raise UserError(f"no dataset {args.dataset!r} on the service; "
                            f"`transient upload DIR --dataset {args.dataset}` creates it")
        job = client.submit_job(dataset.id, args.event, procedure=args.procedure,
                                profile=args.profile, model_name=args.model_name,
                                seed=args.seed, settings=args.settings,
                                stage_settings=args.stage_settings,
                                notify_url=args.notify_url)
        console.print(f"submitted job {job.id} ({args.procedure}, {args.profile}) on "
                      f"dataset {dataset.name}: {job.status}")
        if not args.wait:
            print(job.id)
            return 0
        job = follow(client, job.id, console)
        if job.status != "succeeded":
            raise UserError(f"job {job.id} {job.status}" + (f": {job.error}" if job.error
                                                             else ""))
        outcome = client.job_result(job.id)
    print_selected(outcome["selected"], console)
    model = outcome.get("model")
    if model:
        console.print(f"registered {model['name']} version {model['version']}: "
                      f"`transient models download {model['name']}@{model['version']}`")
    if args.json_out:
        args.json_out.write_text(json.dumps(outcome, indent=1))
        console.print(f"result written to {args.json_out}")
    return 0


@remote
def list_jobs(args: argparse.Namespace) -> int:
    with connect(args) as client:
        jobs = client.jobs(args.status)
    table = Table("id", "status", "stage", "units", "model", "created")
    for job in jobs:
        p = job.progress
        table.add_row(job.id, job.status, f"{p.stage} ({p.stage_number}/{p.stages})",
                      f"{p.done}/{p.total}", job.model_name,
                      job.timings.created_at.strftime("%Y-%m-%d %H:%M:%S"))
    Console().print(table)
    return 0


@remote
def show(args: argparse.Namespace) -> int:
    with connect(args) as client:
        print(client.job(args.job_id).model_dump_json(indent=1))
    return 0


@remote
def cancel(args: argparse.Namespace) -> int:
    with connect(args) as client:
        job = client.cancel_job(args.job_id)
    Console().print(f"job {job.id}: {job.status}")
    return 0


@remote
def report(args: argparse.Namespace) -> int:
    with connect(args) as client:
        client.job_report(args.job_id, args.out)
    Console().print(f"report written to {args.out}")
    return 0


@remote
def result(args: argparse.Namespace) -> int:
    with connect(args) as client:
        outcome = client.job_result(args.job_id)
    text = json.dumps(outcome, indent=1)
    if args.out:
        args.out.write_text(text)
    else:
        print(text)
    return 0
