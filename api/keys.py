"""Workspaces and API keys (SPEC §5: ``Authorization: Bearer <key>``).

A key reads ``tr_<prefix>_<secret>``: ``prefix`` is 12 random hex characters (48 bits)
that identify the key row and may be shown in listings and logs; ``secret`` is
``secrets.token_urlsafe(32)`` (256 random bits). The plaintext is returned once, when the
key is created, and never stored: the database holds the prefix and the SHA-256 of the
whole key.

Why a plain SHA-256 and not bcrypt/scrypt/argon2: slow, salted hashes protect
low-entropy secrets (passwords) against guessing after a database leak. A key with 256
random bits cannot be guessed whatever the hash speed, and a fast hash keeps the check
on every request cheap. The comparison uses :func:`hmac.compare_digest`, and unknown,
malformed and revoked keys all give the same answer (``None`` → the same 401).
"""

from __future__ import annotations

import hashlib
import hmac
import re
import secrets
from datetime import UTC, datetime

from sqlalchemy import select
from sqlalchemy.orm import Session, joinedload

from api.db.models import ApiKey, Workspace

KEY_PREFIX = "tr"
PREFIX_CHARS = 12  # hex
SECRET_BYTES = 32  # 256 bits ≥ 128
DEFAULT_WORKSPACE = "default"
MAX_KEY_LENGTH = 200  # longer input is refused before hashing

_KEY = re.compile(rf"{KEY_PREFIX}_([0-9a-f]{{{PREFIX_CHARS}}})_([A-Za-z0-9_-]{{16,}})")
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,99}")
# hashed when the prefix is unknown, so that path does the same work as a wrong secret
_DUMMY_HASH = hashlib.sha256(b"transient: no such key").hexdigest()


def hash_key(plaintext: str) -> str:
    """The stored form of a key: SHA-256 of the whole key, hex."""
    return hashlib.sha256(plaintext.encode("utf-8")).hexdigest()


def generate_key() -> tuple[str, str, str]:
    """A new key: ``(plaintext, prefix, secret_hash)``; only the last two are stored."""
    prefix = secrets.token_hex(PREFIX_CHARS // 2)
    secret = secrets.token_urlsafe(SECRET_BYTES)
    plaintext = f"{KEY_PREFIX}_{prefix}_{secret}"
    return plaintext, prefix, hash_key(plaintext)


def parse_key(presented: str | None) -> str | None:
    """The prefix of a well-formed key, else ``None``."""
    if not presented or len(presented) > MAX_KEY_LENGTH:
        return None
    match = _KEY.fullmatch(presented)
    return match.group(1) if match else None


def verify(session: Session, presented: str | None) -> Workspace | None:
    """The workspace of a valid, unrevoked key; ``None`` for anything else, alike."""
    prefix = parse_key(presented)
    row = None
    if prefix is not None:
        row = session.scalars(
            select(ApiKey).options(joinedload(ApiKey.workspace)).where(ApiKey.prefix == prefix)
        ).one_or_none()
    expected = row.secret_hash if row is not None else _DUMMY_HASH
    actual = hash_key(presented) if prefix is not None else _DUMMY_HASH[::-1]
    matches = hmac.compare_digest(expected.encode("ascii"), actual.encode("ascii"))
    if row is None or not matches or row.revoked_at is not None:
        return None
    return row.workspace


def validate_workspace_name(name: str) -> str:
    """A workspace name: 1–100 of letters, digits, ``.``, ``_``, ``-`` (first alphanumeric)."""
    if not isinstance(name, str) or not _NAME.fullmatch(name):
        raise ValueError(
            f"invalid workspace name {name!r}: use 1–100 letters, digits, '.', '_' or '-', "
            "starting with a letter or digit"
        )
    return name


def get_workspace(session: Session, name: str) -> Workspace | None:
    return session.scalars(select(Workspace).where(Workspace.name == name)).one_or_none()


def get_or_create_workspace(session: Session, name: str) -> Workspace:
    """The workspace called ``name``, created (and flushed) if it does not exist."""
    workspace = get_workspace(session, validate_workspace_name(name))
    if workspace is None:
        workspace = Workspace(name=name)
        session.add(workspace)
        session.flush()
    return workspace


def create_key(session: Session, workspace: Workspace) -> str:
    """Add a key to ``workspace`` (flushed, not committed); returns the plaintext once."""
    plaintext, prefix, secret_hash = generate_key()
    session.add(ApiKey(workspace=workspace, prefix=prefix, secret_hash=secret_hash))
    session.flush()
    return plaintext


def create_workspace_with_key(session: Session, name: str) -> tuple[Workspace, str]:
    """A new key for the workspace ``name`` (created if needed): ``(workspace, plaintext)``."""
    workspace = get_or_create_workspace(session, name)
    return workspace, create_key(session, workspace)


def revoke_key(session: Session, prefix: str) -> bool:
    """Revoke the key with this prefix (or the key itself); ``False`` if there is none."""
    prefix = parse_key(prefix) or prefix
    return _revoke(session, session.scalars(select(ApiKey).where(
        ApiKey.prefix == prefix)).one_or_none())


def _revoke(session: Session, row: ApiKey | None) -> bool:
    """Mark ``row`` revoked (once: a second revoke keeps the first date); False if None."""
    if row is None:
        return False
    if row.revoked_at is None:
        row.revoked_at = datetime.now(UTC)
        session.flush()
    return True


def workspace_keys(session: Session, workspace_id: str) -> list[ApiKey]:
    """The workspace's keys, oldest first (prefixes and dates; hashes are never shown)."""
    return list(session.scalars(select(ApiKey).where(ApiKey.workspace_id == workspace_id)
                                .order_by(ApiKey.created_at, ApiKey.prefix)))


def _bare_prefix(prefix: str) -> str:
    """``tr_<prefix>``, ``tr_<prefix>_<secret>`` or ``<prefix>`` → ``<prefix>``."""
    prefix = prefix.strip()
    if prefix.startswith(f"{KEY_PREFIX}_"):
        prefix = prefix.split("_")[1]
    return prefix


def workspace_key(session: Session, workspace_id: str, prefix: str | None) -> ApiKey | None:
    """The workspace's key with this prefix, or None (also for another workspace's)."""
    if not prefix:
        return None
    return session.scalars(select(ApiKey).where(
        ApiKey.workspace_id == workspace_id,
        ApiKey.prefix == _bare_prefix(prefix))).one_or_none()


def revoke_workspace_key(session: Session, workspace_id: str, prefix: str) -> bool:
    """Revoke the workspace's key with this prefix; ``False`` if the workspace has none."""
    return _revoke(session, workspace_key(session, workspace_id, prefix))


def ensure_default_workspace(session: Session) -> tuple[Workspace, str | None]:
    """On first start (no workspace at all) create ``default`` with a key.

    Returns ``(workspace, plaintext)`` then, and ``(first workspace, None)`` later. On
    SQLite the surrounding ``BEGIN IMMEDIATE`` transaction makes two simultaneous first
    starts create one workspace; on PostgreSQL the unique name makes the loser fail.
    """
    first = session.scalars(select(Workspace).order_by(Workspace.created_at).limit(1)).first()
    if first is not None:
        return first, None
    return create_workspace_with_key(session, DEFAULT_WORKSPACE)
