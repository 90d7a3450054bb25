"""``transient train``: the systematic search of S III-F or K II-C on a folder dataset.

Runs the job's units on a local process pool with a progress bar, prints the selected
detector with its validation result and the threshold baseline, and writes the job result
(``--json``), the bundle (``--out``) and the HTML report (``--report``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn


def register(commands: argparse._SubParsersAction) -> None:
    p = commands.add_parser("train", help="search for the best detector (S III-F or K II-C)",
                            description=__doc__.splitlines()[0])
    p.add_argument("directory", type=Path, help="dataset in the folder format (labels.json)")
    p.add_argument("--event", required=True, help="event label to detect, e.g. snap")
    p.add_argument("--procedure", choices=("staged", "rnn"), default="staged")
    p.add_argument("--profile", choices=("quick", "standard", "paper"), default="standard")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--workers", type=int, default=None, help="processes (default: all cores)")
    p.add_argument("--cost-fp", type=float, help="cost of a false positive (S eq. 1)")
    p.add_argument("--cost-fn", type=float, help="cost of a false negative (S eq. 1)")
    p.add_argument("--offset", choices=("auto", "baseline", "window"),
                   help="offset removal (default: the procedure's)")
    p.add_argument("--settings", type=_json_object, default={}, metavar="JSON",
                   help='settings overrides as a JSON object, e.g. \'{"seeds": 2}\'')
    p.add_argument("--stage-settings", type=_json_object, default={}, metavar="JSON",
                   help='stage settings overrides, e.g. \'{"refine_points": 1}\'')
    p.add_argument("--out", type=Path, help="write the detector bundle (zip) here")
    p.add_argument("--json", type=Path, help="write the job result (SPEC §5) here")
    p.add_argument("--report", type=Path, help="write the HTML training report here")
    p.set_defaults(handler=run)


def _json_object(text: str) -> dict:
    """A JSON object given on the command line (the same overrides a job submission takes)."""
    try:
        value = json.loads(text)
    except json.JSONDecodeError as exc:
        raise argparse.ArgumentTypeError(f"not JSON: {exc}") from None
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError("must be a JSON object")
    return value


def _overrides(args: argparse.Namespace) -> dict:
    chosen = {"cost_fp": args.cost_fp, "cost_fn": args.cost_fn, "offset": args.offset}
    return {**args.settings, **{k: v for k, v in chosen.items() if v is not None}}


def run(args: argparse.Namespace) -> int:
    from core.preparation import PreparedData
    from core.recordings import RecordingError, load_folder
    from core.search import JobSpec
    from workers.local import LocalExecutor

    from . import UserError
    from .outputs import write_outputs
    from .render import print_selected

    console = Console(stderr=True)
    try:
        dataset = load_folder(args.directory)
        spec = JobSpec.create(args.event, procedure=args.procedure, profile=args.profile,
                              seed=args.seed, settings=_overrides(args),
                              stages=args.stage_settings)
        data = PreparedData.build(dataset, spec.event, spec.settings, spec.seed)
    except (RecordingError, ValueError) as exc:
        raise UserError(str(exc)) from None
    if args.workers is not None and args.workers < 1:
        raise UserError("--workers must be ≥ 1")
    with Progress(TextColumn("{task.description:<12}"), BarColumn(), MofNCompleteColumn(),
                  TimeElapsedColumn(), console=console, transient=False) as bar:
        tasks: dict[str, int] = {}

        def progress(stage: str, done: int, total: int) -> None:
            if stage not in tasks:
                tasks[stage] = bar.add_task(stage, total=max(total, 1))
            bar.update(tasks[stage], completed=done if total else 1)

        executor = LocalExecutor(args.workers, progress)
        result, history, stage_seconds = executor.run(spec, data)
    result["timings"] = {"stages_s": {k: round(v, 3) for k, v in stage_seconds.items()},
                         "total_s": round(sum(stage_seconds.values()), 3),
                         "workers": executor.workers}
    print_selected(result["selected"], Console())
    for warning in result.get("warnings", ()):
        console.print(f"[yellow]warning:[/] {warning}", highlight=False)
    console.print(f"{sum(len(r) for r in history.values())} units on {executor.workers} "
                  f"worker(s) in {result['timings']['total_s']:.1f} s")
    if args.json:
        args.json.write_text(json.dumps(result, indent=1) + "\n")
    write_outputs(result, history, data, bundle=args.out, report=args.report, console=console,
                  directory=args.directory)
    return 0
