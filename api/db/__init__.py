"""Database layer: models, engines and sessions, migrations (see the modules)."""

from .models import ApiKey, Base, Dataset, Recording, Workspace
from .session import make_engine, make_sessionmaker, read_only, transaction

__all__ = [
    "ApiKey",
    "Base",
    "Dataset",
    "Recording",
    "Workspace",
    "make_engine",
    "make_sessionmaker",
    "read_only",
    "transaction",
]
