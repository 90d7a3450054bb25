"""Where a webhook may go: ``notify_url`` checks against server-side request forgery.

The service itself sends the POST, from inside the operator's network, so a workspace
could otherwise aim it at the service's neighbours (``http://127.0.0.1:5432``, a cloud
metadata address, a router's admin page). The body is fixed and the answer is never shown,
but its status is recorded, so an open target list would still let a caller probe ports.

- always: ``http`` or ``https``, a host, no user name or password, at most
  :data:`MAX_URL_CHARS` characters;
- ``TRANSIENT_WEBHOOK_ALLOWED_HOSTS`` set: the host must be one of them (``*.example.com``
  matches its subdomains); those hosts may be internal — the operator vouched for them;
- otherwise, unless ``TRANSIENT_WEBHOOK_ALLOW_PRIVATE``, every address the host stands
  for must be public (not loopback, private, link-local, multicast, reserved or
  unspecified): a literal address is checked at submission, a name when each delivery
  resolves it. Redirects are not followed.

What remains: a name may resolve differently between the check and the connection (DNS
rebinding); where that matters, list the receivers in ``TRANSIENT_WEBHOOK_ALLOWED_HOSTS``.
"""

from __future__ import annotations

import ipaddress
import socket
from fnmatch import fnmatchcase
from urllib.parse import urlsplit

MAX_URL_CHARS = 2048


class TargetRefused(ValueError):
    """The URL may not receive webhooks; the message says why and which setting lifts it."""


def check_url(url: str, allowed_hosts: tuple[str, ...], allow_private: bool) -> str:
    """The host of ``url`` if it may receive webhooks (no DNS lookup); else TargetRefused."""
    if len(url) > MAX_URL_CHARS:
        raise TargetRefused(f"longer than {MAX_URL_CHARS} characters")
    try:
        parts = urlsplit(url)
        parts.port  # noqa: B018 - raises on a malformed port
    except ValueError as exc:
        raise TargetRefused(f"not a URL: {exc}") from None
    if parts.scheme not in ("http", "https"):
        raise TargetRefused("must be an http:// or https:// URL")
    if not parts.hostname:
        raise TargetRefused("must name a host")
    if parts.username is not None or parts.password is not None:
        raise TargetRefused("must not carry a user name or password (the signature "
                            "authenticates the service to the receiver)")
    host = parts.hostname.lower()
    if allowed_hosts:
        if not any(fnmatchcase(host, pattern) for pattern in allowed_hosts):
            raise TargetRefused(f"host {host!r} is not in TRANSIENT_WEBHOOK_ALLOWED_HOSTS")
        return host
    if not allow_private:
        literal = _address(host)
        if literal is not None:
            _public(literal, host)
    return host


def check_resolved(url: str, allowed_hosts: tuple[str, ...], allow_private: bool) -> None:
    """:func:`check_url`, then — unless the host is allowed by name or private targets
    are allowed — every address the host resolves to must be public."""
    host = check_url(url, allowed_hosts, allow_private)
    if allowed_hosts or allow_private:
        return
    port = urlsplit(url).port or 443
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except OSError as exc:
        raise TargetRefused(f"cannot resolve {host!r}: {exc}") from None
    for info in infos:
        _public(ipaddress.ip_address(info[4][0]), host)


def _address(host: str) -> ipaddress.IPv4Address | ipaddress.IPv6Address | None:
    try:
        return ipaddress.ip_address(host.strip("[]"))
    except ValueError:
        return None


def _public(address: ipaddress.IPv4Address | ipaddress.IPv6Address, host: str) -> None:
    mapped = getattr(address, "ipv4_mapped", None)
    address = mapped or address
    if not address.is_global or address.is_multicast:
        raise TargetRefused(f"{host!r} is a non-public address ({address}); set "
                            "TRANSIENT_WEBHOOK_ALLOWED_HOSTS (or "
                            "TRANSIENT_WEBHOOK_ALLOW_PRIVATE=true) to send webhooks there")
