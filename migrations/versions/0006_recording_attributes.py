"""Outside data and lifecycle: a recording's attributes, its first sample's time and the
options it was read with; a job outlives its dataset (``jobs.dataset_id`` SET NULL).

Revision ID: 0006
Revises: 0005
Create Date: 2026-12-16
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0006"
down_revision: str | Sequence[str] | None = "0005"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("recordings") as batch:
        batch.add_column(sa.Column("attributes", sa.JSON(), nullable=False,
                                   server_default=sa.text("'{}'")))
        batch.add_column(sa.Column("t0", sa.Float(), nullable=False,
                                   server_default=sa.text("0")))
        batch.add_column(sa.Column("read_options", sa.JSON(), nullable=False,
                                   server_default=sa.text("'{}'")))
    with op.batch_alter_table("jobs") as batch:
        batch.drop_constraint("fk_jobs_dataset_id_datasets", type_="foreignkey")
        batch.alter_column("dataset_id", existing_type=sa.String(length=36), nullable=True)
        batch.create_foreign_key("fk_jobs_dataset_id_datasets", "datasets", ["dataset_id"],
                                 ["id"], ondelete="SET NULL")


def downgrade() -> None:
    op.execute("DELETE FROM jobs WHERE dataset_id IS NULL")
    with op.batch_alter_table("jobs") as batch:
        batch.drop_constraint("fk_jobs_dataset_id_datasets", type_="foreignkey")
        batch.alter_column("dataset_id", existing_type=sa.String(length=36), nullable=False)
        batch.create_foreign_key("fk_jobs_dataset_id_datasets", "datasets", ["dataset_id"],
                                 ["id"], ondelete="RESTRICT")
    with op.batch_alter_table("recordings") as batch:
        batch.drop_column("read_options")
        batch.drop_column("t0")
        batch.drop_column("attributes")
