"""What the remote commands share (``upload``, ``jobs``, ``models``): where the service is
and its key, one :class:`api.client.Client`, and errors as one line; and ``transient
upload DIR --dataset NAME``.

The service is ``--url``, else ``TRANSIENT_URL``, else http://127.0.0.1:8000; the key is
read from ``--key-file``, else ``TRANSIENT_API_KEY``, else the key file of an embedded
``transient serve`` in ``$TRANSIENT_DATA_DIR`` (default ``./transient-data/api-key``).
"""

from __future__ import annotations

import argparse
import functools
from collections.abc import Callable
from pathlib import Path

from rich.console import Console


def add_connection(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("service")
    group.add_argument("--url", help="the service (default: TRANSIENT_URL, else "
                                     "http://127.0.0.1:8000)")
    group.add_argument("--key-file", type=Path,
                       help="a file holding the API key (default: TRANSIENT_API_KEY, else "
                            "$TRANSIENT_DATA_DIR/api-key)")


def connect(args: argparse.Namespace):
    """The client of the service the options (or the environment) name."""
    from api.client import Client

    from . import UserError

    try:
        return Client.from_env(args.url, args.key_file)
    except OSError as exc:
        raise UserError(f"cannot read the API key: {exc}") from None


def remote(handler: Callable[[argparse.Namespace], int]) -> Callable[[argparse.Namespace], int]:
    """Run ``handler``, reporting the service's problems and unreachable services as one
    line (``transient CMD: error: ...``) instead of a traceback."""

    @functools.wraps(handler)
    def run(args: argparse.Namespace) -> int:
        import httpx

        from api.client import ApiError
        from api.client.folder import FolderError

        from . import UserError

        try:
            return handler(args)
        except ApiError as exc:
            raise UserError(str(exc)) from None
        except httpx.HTTPError as exc:
            where = args.url or "the service"
            raise UserError(f"cannot reach {where}: {exc}") from None
        except FolderError as exc:
            raise UserError(str(exc)) from None

    return run


def register(commands: argparse._SubParsersAction) -> None:
    p = commands.add_parser(
        "upload", help="create or extend a dataset on the service from a folder",
        description="Upload a folder of the folder format (labels.json and its files) "
                    "into the dataset NAME, creating it if needed, through the zip import "
                    "(in batches for large folders). Files already there are kept, not "
                    "duplicated, so running it again after an error carries on.")
    p.add_argument("dir", type=Path, help="the folder (labels.json and the files it names)")
    p.add_argument("--dataset", required=True, help="the dataset's name (or id)")
    p.add_argument("--batch-mb", type=int, default=256,
                   help="files per zip, in MiB (default 256)")
    add_connection(p)
    p.set_defaults(handler=upload)


@remote
def upload(args: argparse.Namespace) -> int:
    from api.client.folder import read_entries

    from . import UserError
    from .progress import transfer_bar

    if args.batch_mb <= 0:
        raise UserError("--batch-mb must be positive")
    read_entries(args.dir)  # a folder that cannot be sent creates no dataset
    console = Console()
    with connect(args) as client:
        dataset = client.find_dataset(args.dataset)
        if dataset is None:
            dataset = client.create_dataset(args.dataset)
            console.print(f"created dataset {dataset.name} ({dataset.id})")
        with transfer_bar(console) as bar:
            tasks: dict[str, int] = {}

            def progress(label: str, done: int, total: int) -> None:
                if label not in tasks:
                    tasks[label] = bar.add_task(label, total=total or None)
                bar.update(tasks[label], completed=done)

            result = client.import_folder(dataset.id, args.dir, progress=progress,
                                          batch_bytes=args.batch_mb << 20)
    console.print(f"dataset {dataset.name} ({dataset.id}): {result.created} recording(s) "
                  f"added, {result.existing} already there")
    return 0
