"""Re-thresholded versions: several versions of a model may come from one job.

Revision ID: 0008
Revises: 0007
Create Date: 2026-12-16
"""

from collections.abc import Sequence

from alembic import op

revision: str = "0008"
down_revision: str | Sequence[str] | None = "0007"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("model_versions") as batch:
        batch.drop_constraint("uq_model_versions_job_id", type_="unique")
        batch.create_index(batch.f("ix_model_versions_job_id"), ["job_id"], unique=False)


def downgrade() -> None:
    with op.batch_alter_table("model_versions") as batch:
        batch.drop_index(batch.f("ix_model_versions_job_id"))
        batch.create_unique_constraint("uq_model_versions_job_id", ["job_id"])
