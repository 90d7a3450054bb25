"""Progress bars of the remote commands: a job's stages (with the service's ETA) and
file transfers (bytes, rate, ETA)."""

from __future__ import annotations

from datetime import timedelta

from rich.console import Console
from rich.progress import (
    BarColumn,
    DownloadColumn,
    MofNCompleteColumn,
    Progress,
    ProgressColumn,
    Task,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
    TransferSpeedColumn,
)
from rich.text import Text

from api.jobs.schemas import JobOut


class ServiceEta(ProgressColumn):
    """The ETA the service estimated for the stage (``progress.eta_s``), or "–"."""

    def render(self, task: Task) -> Text:
        eta = task.fields.get("eta_s")
        if task.finished:
            return Text("done", style="progress.remaining")
        if eta is None:
            return Text("ETA –", style="progress.remaining")
        return Text(f"ETA {timedelta(seconds=round(eta))}", style="progress.remaining")


class JobBars:
    """One bar per stage of a job, fed with each polled view (``Client.wait``'s
    ``on_progress``); earlier stages are complete once a later one shows."""

    def __init__(self, console: Console | None = None) -> None:
        self.progress = Progress(TextColumn("   {task.description:<12}"), BarColumn(),
                                 MofNCompleteColumn(), ServiceEta(), TimeElapsedColumn(),
                                 console=console)
        self.tasks: dict[str, int] = {}

    def __enter__(self) -> JobBars:
        self.progress.__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        self.progress.__exit__(*exc)

    def update(self, job: JobOut) -> None:
        p = job.progress
        if p.stage not in self.tasks:
            for task in self.tasks.values():
                self.progress.update(task, completed=self.progress.tasks[task].total)
            self.tasks[p.stage] = self.progress.add_task(p.stage, total=max(p.total, 1),
                                                         eta_s=None)
        done = p.done if job.status != "succeeded" else p.total
        self.progress.update(self.tasks[p.stage], completed=done, total=max(p.total, 1),
                             eta_s=p.eta_s)


def transfer_bar(console: Console | None = None) -> Progress:
    """A bar for bytes on their way: size, rate and rich's own ETA."""
    return Progress(TextColumn("   {task.description}"), BarColumn(), DownloadColumn(),
                    TransferSpeedColumn(), TimeRemainingColumn(), console=console)
