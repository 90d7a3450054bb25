"""``transient worker``: a Celery worker of the distributed mode (SPEC §6).

Reads the same ``TRANSIENT_*`` settings as the service (database URL, broker URL, shared
artifacts directory); refuses to start when the broker is not set, the settings are
inconsistent (the visibility timeout must outlast a unit's hard time limit), or the
database is not at the schema head. Its logs — Celery's own lines included — go to stderr
one JSON object per line (``--log-format text`` or ``TRANSIENT_LOG_FORMAT=text`` for a
terminal; the JSON format also leaves out Celery's start-up banner, which is not JSON).

SIGTERM is Celery's warm shutdown: take no new message, let each pool process finish its
unit, exit. A pool process that gets SIGTERM itself (``kill -TERM -<pgid>``, systemd)
hands its unit back instead (see ``workers/runner.py``).
"""

from __future__ import annotations

import argparse
import os
import socket
from pathlib import Path


def register(commands: argparse._SubParsersAction) -> None:
    p = commands.add_parser("worker", help="run a Celery worker (distributed mode)",
                            description=__doc__.splitlines()[0])
    p.add_argument("--concurrency", type=int, default=None,
                   help="unit processes (default: all cores)")
    p.add_argument("--data-dir", type=Path, help="data directory (TRANSIENT_DATA_DIR)")
    p.add_argument("--loglevel", help="debug, info, … (TRANSIENT_LOG_LEVEL, default info)")
    p.add_argument("--log-format", choices=("json", "text"),
                   help="stderr log lines: json (default) or text (TRANSIENT_LOG_FORMAT)")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from api.db import make_engine
    from api.db.migrate import current, head
    from api.observability.logs import setup_logging
    from api.settings import SettingsError, load_settings
    from workers.celery_app import QUEUE, make_celery, use_transient_logging

    from . import UserError

    try:
        settings = load_settings(data_dir=args.data_dir, log_format=args.log_format,
                                 log_level=args.loglevel)
    except SettingsError as exc:
        raise UserError(str(exc)) from None
    setup_logging(settings.log_format, settings.log_level)
    if settings.broker_url is None:
        raise UserError("TRANSIENT_BROKER_URL is not set: `transient worker` serves the "
                        "distributed mode (the embedded `transient serve` runs its own pool)")
    if args.concurrency is not None and args.concurrency < 1:
        raise UserError("--concurrency must be ≥ 1")
    engine = make_engine(settings.effective_database_url)
    try:
        at = current(engine)
    finally:
        engine.dispose()
    if at != head():
        raise UserError(f"the database is at revision {at}, not {head()}: run "
                        "`transient db upgrade` first")
    settings.ensure_dirs()
    app = make_celery(settings)
    use_transient_logging(settings.log_format, settings.log_level)
    concurrency = args.concurrency or os.cpu_count() or 1
    quiet = ["--quiet"] if settings.log_format == "json" else []
    app.worker_main([*quiet, "worker", f"--concurrency={concurrency}",
                     f"--loglevel={settings.log_level}", "-Q", QUEUE,
                     "-n", f"transient-{os.getpid()}@{socket.gethostname()}",
                     "--without-gossip", "--without-mingle", "--pool=prefork"])
    return 0
