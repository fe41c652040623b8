"""compensation settings per robot: tolerance_mm and per-region overrides

Revision ID: 0009
Revises: 0008
Create Date: 2026-12-18
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0009"
down_revision = "0008"
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table(
        "compensation_settings",
        sa.Column("robot_id", sa.Integer(), sa.ForeignKey("robots.id"), primary_key=True),
        sa.Column("tolerance_mm", sa.Float(), nullable=True),
        sa.Column("regions", sa.JSON(), nullable=False),
        sa.Column("updated_at", sa.DateTime(timezone=True), nullable=False),
    )


def downgrade() -> None:
    op.drop_table("compensation_settings")
