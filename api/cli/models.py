"""``transient models list | versions NAME | download NAME[@VERSION|ALIAS]``: the model
registry of the service (``--url``/``--key-file`` or ``TRANSIENT_URL``/``TRANSIENT_API_KEY``)."""

from __future__ import annotations

import argparse
from pathlib import Path

from rich.console import Console
from rich.table import Table

from .remote import add_connection, connect, remote


def register(commands: argparse._SubParsersAction) -> None:
    p = commands.add_parser("models", help="the model registry on the service",
                            description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="models_command", required=True, metavar="SUBCOMMAND")
    ls = sub.add_parser("list", help="the workspace's models")
    ls.set_defaults(handler=list_models)
    v = sub.add_parser("versions", help="a model's versions, newest first")
    v.add_argument("name", metavar="NAME")
    v.set_defaults(handler=versions)
    d = sub.add_parser("download", help="save a version's bundle")
    d.add_argument("spec", metavar="NAME[@VERSION|ALIAS]",
                   help="e.g. snap (the newest), snap@3, snap@production")
    d.add_argument("--out", type=Path, help="the file (default: NAME-vVERSION.zip)")
    d.set_defaults(handler=download)
    for parser in (ls, v, d):
        add_connection(parser)


def parse_spec(spec: str) -> tuple[str, str | None]:
    """``NAME[@VERSION|ALIAS]`` → (name, version or alias or None)."""
    from . import UserError

    name, _, version = spec.partition("@")
    if not name or (spec.endswith("@") or "@" in version):
        raise UserError(f"{spec!r}: expected NAME, NAME@VERSION or NAME@ALIAS")
    return name, version or None


@remote
def list_models(args: argparse.Namespace) -> int:
    with connect(args) as client:
        models = client.models()
    table = Table("name", "latest version", "aliases", "created")
    for m in models:
        aliases = ", ".join(f"{a} → {v}" for a, v in sorted(m.aliases.items()))
        table.add_row(m.name, str(m.latest_version), aliases or "—",
                      m.created_at.strftime("%Y-%m-%d %H:%M:%S"))
    Console().print(table)
    return 0


@remote
def versions(args: argparse.Namespace) -> int:
    with connect(args) as client:
        rows = client.versions(args.name)
    table = Table("version", "kind", "channels", "npre/npost", "validation stream",
                  "aliases", "job", "created")
    for v in rows:
        s = v.selected.get("validation", {}).get("stream", {})
        stream = (f"{s.get('hits')} hits, {s.get('false_alarms')} false alarms, "
                  f"{s.get('misses')} misses") if s else "—"
        table.add_row(str(v.version), v.kind, ", ".join(v.selected.get("channels", [])),
                      f"{v.selected.get('npre')}/{v.selected.get('npost')}", stream,
                      ", ".join(v.aliases) or "—", v.job_id or "—",
                      v.created_at.strftime("%Y-%m-%d %H:%M:%S"))
    Console().print(table)
    return 0


@remote
def download(args: argparse.Namespace) -> int:
    from . import UserError
    from .progress import transfer_bar

    name, version = parse_spec(args.spec)
    with connect(args) as client:
        if version is None:
            newest = client.versions(name)
            if not newest:
                raise UserError(f"model {name!r} has no version yet")
            number = newest[0].version
        else:
            number = client.version(name, version).version
        out = args.out or Path(f"{name}-v{number}.zip")
        with transfer_bar() as bar:
            task = bar.add_task(out.name, total=None)
            client.download_bundle(name, number, out, progress=lambda done, total:
                                   bar.update(task, completed=done, total=total))
    Console().print(f"{name} version {number} saved to {out}")
    return 0
