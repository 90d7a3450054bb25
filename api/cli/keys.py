"""``transient keys create --workspace NAME``: a new API key, printed once (SPEC §5)."""

from __future__ import annotations

import argparse
import sys

from .db import add_data_dir, settings_from


def register(commands: argparse._SubParsersAction) -> None:
    p = commands.add_parser(
        "keys", help="API keys", description="Manage the API keys of workspaces.",
    )
    sub = p.add_subparsers(dest="keys_command", required=True, metavar="ACTION")
    create = sub.add_parser(
        "create", help="create an API key (and the workspace if needed); prints it once",
        description="Create an API key for a workspace, creating the workspace if it does "
        "not exist, and print the key on stdout. Only its hash is stored: it cannot be "
        "shown again. The database is migrated first if needed.",
    )
    create.add_argument("--workspace", required=True, metavar="NAME", help="workspace name")
    add_data_dir(create)
    create.set_defaults(handler=run_create)


def run_create(args: argparse.Namespace) -> int:
    from sqlalchemy.engine import make_url
    from sqlalchemy.exc import SQLAlchemyError

    from api.db import make_engine, make_sessionmaker, migrate, transaction
    from api.keys import create_workspace_with_key, get_workspace, validate_workspace_name

    from . import UserError

    try:
        name = validate_workspace_name(args.workspace)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    settings = settings_from(args)
    url = settings.effective_database_url
    shown = make_url(url).render_as_string(hide_password=True)
    engine = make_engine(url)
    try:
        migrate.upgrade(engine)
        with transaction(make_sessionmaker(engine)) as session:
            existed = get_workspace(session, name) is not None
            workspace, plaintext = create_workspace_with_key(session, name)
            prefix = plaintext.split("_")[1]
    except SQLAlchemyError as exc:
        raise UserError(f"cannot create the key in {shown}: {exc.__class__.__name__}: "
                        f"{str(exc).splitlines()[0]}") from None
    finally:
        engine.dispose()
    print(plaintext, flush=True)
    print(
        f"{'added a key to' if existed else 'created'} workspace {workspace.name!r} in {shown}; "
        f"key prefix tr_{prefix}. This is the only time the key is shown: store it now.",
        file=sys.stderr,
    )
    return 0
