"""Database layer: models, engines and sessions, migrations (see the modules)."""

from .models import (
    FINAL_STATUSES,
    ApiKey,
    Base,
    Dataset,
    Job,
    JobUnit,
    Model,
    ModelAlias,
    ModelVersion,
    Recording,
    WebhookDelivery,
    Workspace,
)
from .session import (
    in_transaction,
    make_engine,
    make_sessionmaker,
    read_only,
    retrying,
    transaction,
)

__all__ = [
    "FINAL_STATUSES",
    "ApiKey",
    "Base",
    "Dataset",
    "Job",
    "JobUnit",
    "Model",
    "ModelAlias",
    "ModelVersion",
    "Recording",
    "WebhookDelivery",
    "Workspace",
    "in_transaction",
    "make_engine",
    "make_sessionmaker",
    "read_only",
    "retrying",
    "transaction",
]
