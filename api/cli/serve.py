"""``transient serve``: the HTTP service, embedded by default (SQLite and a local store).

On start it upgrades its database (Alembic head); on the very first start it creates a
workspace and an API key, writes the key to ``<data-dir>/api-key`` readable by this user
only, and says where it is.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from rich.console import Console

KEY_FILE = "api-key"


def register(commands: argparse._SubParsersAction) -> None:
    p = commands.add_parser("serve", help="run the HTTP service (embedded by default)",
                            description=__doc__.splitlines()[0])
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=int, default=8000)
    p.add_argument("--data-dir", type=Path, help="data directory (TRANSIENT_DATA_DIR)")
    p.set_defaults(handler=run)


def write_key_file(path: Path, key: str) -> None:
    """Write the key so that only this user can read it (created 0600, never widened)."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as handle:
        handle.write(key + "\n")
    os.chmod(path, 0o600)


def prepare(settings, console: Console) -> None:
    """Upgrade the database and, on the first start, create the default workspace's key."""
    from api.datasets.service import referenced_blobs
    from api.db import make_engine, make_sessionmaker, transaction
    from api.db.migrate import upgrade
    from api.keys import ensure_default_workspace
    from api.storage import ArtifactStore

    settings.data_dir.mkdir(parents=True, exist_ok=True)
    engine = make_engine(settings.effective_database_url)
    try:
        upgrade(engine)
        with transaction(make_sessionmaker(engine)) as session:
            workspace, key = ensure_default_workspace(session)
            name = workspace.name
            referenced = referenced_blobs(session)
        # files a crash left between storing and committing; young ones may be in flight
        removed = ArtifactStore(settings.effective_artifacts_dir).sweep(referenced)
        if removed:
            console.print(f"swept {len(removed)} unreferenced artifact(s)")
    finally:
        engine.dispose()
    if key is not None:
        path = settings.data_dir / KEY_FILE
        write_key_file(path, key)
        console.print(f"created workspace '{name}'; its API key is in {path.resolve()} "
                      "(readable only by you)")


def run(args: argparse.Namespace) -> int:
    import uvicorn

    from api.app import create_app
    from api.settings import SettingsError, load_settings

    from . import UserError

    console = Console(stderr=True)
    try:
        settings = load_settings(data_dir=args.data_dir)
    except SettingsError as exc:
        raise UserError(str(exc)) from None
    from workers.runtime import ServiceRuntime

    prepare(settings, console)
    runtime = ServiceRuntime(settings).start()
    mode = (f"local pool of {runtime.pool.size}" if runtime.pool is not None
            else "Celery workers via the broker")
    console.print(f"serving on http://{args.host}:{args.port} (docs at /docs); jobs run on "
                  f"the {mode}")
    try:
        uvicorn.run(create_app(settings, job_events=runtime), host=args.host, port=args.port,
                    log_level="warning")
    finally:
        runtime.stop()
    return 0
