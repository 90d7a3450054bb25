"""``transient db upgrade``: apply the Alembic migrations (SPEC §5, §6)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

DATA_DIR_HELP = (
    "data directory of the embedded store (default: $TRANSIENT_DATA_DIR or ./transient-data); "
    "ignored when TRANSIENT_DATABASE_URL is set"
)


def add_data_dir(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--data-dir", type=Path, default=None, metavar="DIR", help=DATA_DIR_HELP)


def settings_from(args: argparse.Namespace):
    """The service settings with ``--data-dir`` over the environment; a UserError if bad."""
    from api.settings import SettingsError, load_settings

    from . import UserError

    try:
        return load_settings(data_dir=getattr(args, "data_dir", None))
    except SettingsError as exc:
        raise UserError(str(exc)) from None


def register(commands: argparse._SubParsersAction) -> None:
    p = commands.add_parser(
        "db", help="database maintenance (migrations)",
        description="Database maintenance. The database is TRANSIENT_DATABASE_URL, or the "
        "SQLite file in the data directory.",
    )
    sub = p.add_subparsers(dest="db_command", required=True, metavar="ACTION")
    up = sub.add_parser(
        "upgrade", help="apply the migrations up to the newest (alembic upgrade head)",
        description="Apply the Alembic migrations up to the newest revision; safe to repeat.",
    )
    add_data_dir(up)
    up.add_argument("--revision", default="head", help="target revision (default: head)")
    up.set_defaults(handler=run_upgrade)


def run_upgrade(args: argparse.Namespace) -> int:
    from sqlalchemy.engine import make_url
    from sqlalchemy.exc import SQLAlchemyError

    from api.db import migrate

    from . import UserError

    settings = settings_from(args)
    url = settings.effective_database_url
    shown = make_url(url).render_as_string(hide_password=True)
    before = None
    try:
        before = migrate.current(url)
        migrate.upgrade(url, args.revision)
        after = migrate.current(url)
    except SQLAlchemyError as exc:
        raise UserError(f"cannot migrate {shown}: {exc.__class__.__name__}: "
                        f"{str(exc).splitlines()[0]}") from None
    if before == after:
        print(f"{shown} is at revision {after} already", file=sys.stderr)
    else:
        print(f"upgraded {shown} from {before or 'an empty database'} to revision {after}",
              file=sys.stderr)
    return 0
