"""``transient serve``: the HTTP service, embedded by default (SQLite and a local store).

On start it upgrades its database (Alembic head); on the very first start it creates a
workspace and an API key, writes the key to ``<data-dir>/api-key`` readable by this user
only, and says where it is. Logs go to stderr, one JSON object per line by default
(``--log-format text`` or ``TRANSIENT_LOG_FORMAT=text`` for a terminal).

SIGTERM or Ctrl+C stops it gracefully: uvicorn stops accepting connections and finishes
the requests in flight, the local pool takes no new unit, then the supervisor stops and
each pool process finishes its unit (or, if it got the signal itself, hands it back).
"""

from __future__ import annotations

import argparse
import logging
import os
import signal
import time
from collections.abc import Callable
from pathlib import Path

KEY_FILE = "api-key"
#: uvicorn's exit status when it could not start (e.g. the port is taken)
STARTUP_FAILURE = 3

log = logging.getLogger("transient.serve")


def register(commands: argparse._SubParsersAction) -> None:
    p = commands.add_parser("serve", help="run the HTTP service (embedded by default)",
                            description=__doc__.splitlines()[0])
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=int, default=8000)
    p.add_argument("--data-dir", type=Path, help="data directory (TRANSIENT_DATA_DIR)")
    p.add_argument("--log-format", choices=("json", "text"),
                   help="stderr log lines: json (default) or text (TRANSIENT_LOG_FORMAT)")
    p.set_defaults(handler=run)


def write_key_file(path: Path, key: str) -> None:
    """Write the key so that only this user can read it (created 0600, never widened)."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as handle:
        handle.write(key + "\n")
    os.chmod(path, 0o600)


def prepare(settings, say: Callable[[str], None]) -> None:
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
            say(f"swept {len(removed)} unreferenced artifact(s)")
    finally:
        engine.dispose()
    if key is not None:
        path = settings.data_dir / KEY_FILE
        write_key_file(path, key)
        say(f"created workspace '{name}'; its API key is in {path.resolve()} "
            "(readable only by you)")


def announcer(log_format: str) -> Callable[[str], None]:
    """How the service tells its operator something: a log line in the JSON format, the
    same console line as ever in the text format."""
    if log_format == "json":
        return log.info
    from rich.console import Console

    console = Console(stderr=True)
    return lambda message: console.print(message, markup=False, highlight=False)


def _server_class():
    import uvicorn

    class Server(uvicorn.Server):
        """uvicorn's server, telling ``on_exit`` as soon as a signal asks it to stop (the
        local pool then takes no new unit, and replaces no process that got the signal
        too, while uvicorn finishes the requests in flight)."""

        def __init__(self, config: uvicorn.Config, on_exit: Callable[[], None]) -> None:
            super().__init__(config)
            self.on_exit = on_exit

        def handle_exit(self, sig: int, frame: object) -> None:
            self.on_exit()
            super().handle_exit(sig, frame)

    return Server


def run(args: argparse.Namespace) -> int:
    import uvicorn

    from api.app import create_app
    from api.observability.logs import setup_logging
    from api.settings import SettingsError, load_settings

    from . import UserError

    Server = _server_class()

    try:
        settings = load_settings(data_dir=args.data_dir, log_format=args.log_format)
    except SettingsError as exc:
        raise UserError(str(exc)) from None
    setup_logging(settings.log_format, settings.log_level)
    say = announcer(settings.log_format)
    from workers.runtime import ServiceRuntime

    prepare(settings, say)
    runtime = ServiceRuntime(settings).start()
    mode = (f"local pool of {runtime.pool.size}" if runtime.pool is not None
            else "Celery workers via the broker")
    app = create_app(settings, job_events=runtime, queue_length=runtime.queue_length)
    # our own access log (api.observability.middleware) replaces uvicorn's; log_config=None
    # leaves the logging set up above alone (uvicorn's lines propagate to it)
    asked: list[bool] = []

    def stop_soon() -> None:
        # once only, the flag first: a signal handled inside request_stop (which takes an
        # event's lock) must not call it again
        if not asked:
            asked.append(True)
            runtime.request_stop()

    server = Server(uvicorn.Config(app, host=args.host, port=args.port, log_level="warning",
                                   log_config=None, access_log=False), stop_soon)

    def graceful(signum: int, _frame: object) -> None:
        # uvicorn installs its own handlers while it runs and calls this one again once it
        # has shut down; before that (or after) it must not kill the process outright, or
        # the runtime below is never stopped
        server.should_exit = True
        stop_soon()

    previous = {sig: signal.signal(sig, graceful) for sig in (signal.SIGTERM, signal.SIGINT)}
    say(f"serving on http://{args.host}:{args.port} (docs at /docs); jobs run on the {mode}")
    try:
        server.run()
    finally:
        signal.signal(signal.SIGINT, previous[signal.SIGINT])  # Ctrl+C again: stop now
        started = time.monotonic()
        stop_soon()
        runtime.stop()
        log.info("stopped the supervisor and the %s in %.1f s", mode,
                 time.monotonic() - started)
    return 0 if server.started else STARTUP_FAILURE
