"""``transient keys create|list|revoke --workspace NAME``: API keys of a workspace.

``create`` prints a new key once (SPEC §5); ``list`` prints the prefixes, dates and
whether each key is revoked (never a secret); ``revoke PREFIX`` makes a key answer 401."""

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
    listing = sub.add_parser(
        "list", help="list a workspace's API keys (prefixes only)",
        description="Print one line per key of the workspace: tr_<prefix>, when it was "
        "created, and when it was revoked (or 'active'). Secrets are never shown.")
    listing.add_argument("--workspace", required=True, metavar="NAME", help="workspace name")
    add_data_dir(listing)
    listing.set_defaults(handler=run_list)
    revoke = sub.add_parser(
        "revoke", help="revoke an API key of a workspace",
        description="Revoke the workspace's key with this prefix (tr_<prefix>, <prefix> or "
        "the whole key): it answers 401 from now on.")
    revoke.add_argument("prefix", metavar="PREFIX", help="the key's prefix")
    revoke.add_argument("--workspace", required=True, metavar="NAME", help="workspace name")
    add_data_dir(revoke)
    revoke.set_defaults(handler=run_revoke)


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


def _in_workspace(args: argparse.Namespace, action):
    """``action(session, workspace)`` in one transaction on the migrated database."""
    from sqlalchemy.engine import make_url
    from sqlalchemy.exc import SQLAlchemyError

    from api.db import make_engine, make_sessionmaker, migrate, transaction
    from api.keys import get_workspace, validate_workspace_name

    from . import UserError

    try:
        name = validate_workspace_name(args.workspace)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    url = settings_from(args).effective_database_url
    shown = make_url(url).render_as_string(hide_password=True)
    engine = make_engine(url)
    try:
        migrate.upgrade(engine)
        with transaction(make_sessionmaker(engine)) as session:
            workspace = get_workspace(session, name)
            if workspace is None:
                raise UserError(f"no workspace {name!r} in {shown}")
            return action(session, workspace)
    except SQLAlchemyError as exc:
        raise UserError(f"cannot read the keys in {shown}: {exc.__class__.__name__}: "
                        f"{str(exc).splitlines()[0]}") from None
    finally:
        engine.dispose()


def run_list(args: argparse.Namespace) -> int:
    from api.keys import KEY_PREFIX, workspace_keys

    def lines(session, workspace) -> list[str]:
        return [f"{KEY_PREFIX}_{row.prefix}\t{row.created_at.isoformat()}\t"
                f"{row.revoked_at.isoformat() if row.revoked_at else 'active'}"
                for row in workspace_keys(session, workspace.id)]

    for line in _in_workspace(args, lines):
        print(line, flush=True)
    return 0


def run_revoke(args: argparse.Namespace) -> int:
    from api.keys import revoke_workspace_key

    from . import UserError

    if not _in_workspace(args, lambda s, w: revoke_workspace_key(s, w.id, args.prefix)):
        raise UserError(f"workspace {args.workspace!r} has no key {args.prefix!r}")
    print(f"revoked {args.prefix} of workspace {args.workspace!r}", file=sys.stderr)
    return 0
