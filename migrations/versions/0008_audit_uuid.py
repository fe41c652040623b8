"""audit entries get a UUID (unique): a replayed spool entry is stored once

Revision ID: 0008
Revises: 0007
Create Date: 2026-12-18
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0008"
down_revision = "0007"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("audit_log", schema=None) as batch_op:
        batch_op.add_column(sa.Column("uuid", sa.Uuid(as_uuid=False), nullable=True))
    # entries stored before have none: give each a random one (version 4 on PostgreSQL; 128
    # random bits in SQLite's 32-hex-digit form, which is how SQLAlchemy stores a Uuid there)
    if op.get_bind().dialect.name == "postgresql":
        op.execute("UPDATE audit_log SET uuid = gen_random_uuid() WHERE uuid IS NULL")
    else:
        op.execute("UPDATE audit_log SET uuid = lower(hex(randomblob(16))) WHERE uuid IS NULL")
    with op.batch_alter_table("audit_log", schema=None) as batch_op:
        batch_op.alter_column("uuid", existing_type=sa.Uuid(as_uuid=False), nullable=False)
        batch_op.create_index(batch_op.f("ix_audit_log_uuid"), ["uuid"], unique=True)


def downgrade() -> None:
    with op.batch_alter_table("audit_log", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_audit_log_uuid"))
        batch_op.drop_column("uuid")
