"""Seeds derived from a job seed and a unit's identity, never from execution order."""

from __future__ import annotations

import hashlib
import json


def derive_seed(seed: int, *identity: str | int | float) -> int:
    """A 32-bit seed from ``seed`` and an identity (stage, configuration, repetition).

    A content hash, so it is the same in every process and on every machine (Python's
    ``hash`` is salted per process).
    """
    digest = hashlib.sha256(json.dumps([int(seed), *identity]).encode()).digest()
    return int.from_bytes(digest[:4], "little")


def derive_seeds(seed: int, count: int, *identity: str | int | float) -> list[int]:
    """``count`` seeds for the repetitions of one configuration (S III-C: N_seeds)."""
    return [derive_seed(seed, *identity, k) for k in range(count)]
