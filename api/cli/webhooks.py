"""``transient webhooks secret | deliveries``: the workspace's webhook signing secret and
the delivery log, on the service (``--url``/``--key-file`` or the environment)."""

from __future__ import annotations

import argparse

from rich.console import Console
from rich.table import Table

from .remote import add_connection, connect, remote


def register(commands: argparse._SubParsersAction) -> None:
    p = commands.add_parser("webhooks", help="webhook secret and deliveries on the service",
                            description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="webhooks_command", required=True, metavar="SUBCOMMAND")
    s = sub.add_parser("secret", help="create or replace the workspace's webhook secret "
                                      "and print it (it is shown only this once)")
    s.set_defaults(handler=secret)
    d = sub.add_parser("deliveries", help="recent webhooks: status, attempts, last answer")
    d.add_argument("--job", help="only this job's")
    d.set_defaults(handler=deliveries)
    for parser in (s, d):
        add_connection(parser)


@remote
def secret(args: argparse.Namespace) -> int:
    with connect(args) as client:
        print(client.rotate_webhook_secret().secret)
    return 0


@remote
def deliveries(args: argparse.Namespace) -> int:
    with connect(args) as client:
        rows = client.webhook_deliveries(args.job)
    table = Table("job", "url", "status", "attempts", "last answer", "delivered")
    for d in rows:
        last = str(d.last_status_code) if d.last_status_code else (d.last_error or "—")
        table.add_row(d.job_id, d.url, d.status, str(d.attempts), last,
                      d.delivered_at.strftime("%H:%M:%S") if d.delivered_at else "—")
    Console().print(table)
    return 0
