"""API keys (admin only)."""

from __future__ import annotations

from datetime import datetime
from typing import Literal

from fastapi import APIRouter, Request
from pydantic import BaseModel, ConfigDict, Field

from app.api.deps import AdminDep, PathId, SessionDep
from app.schemas.common import Label
from app.services import keys as service

router = APIRouter(prefix="/api/v1/api-keys", tags=["auth"])


class KeyCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")

    name: Label = Field(min_length=1, max_length=100)
    role: Literal["admin", "engineer", "hmi"]


class KeyCreated(BaseModel):
    id: int
    name: str
    role: str
    key: str = Field(description="the secret; shown once, stored only as SHA-256")


class KeyOut(BaseModel):
    id: int
    name: str
    role: str
    created_at: datetime
    revoked_at: datetime | None


@router.post("", status_code=201, response_model=KeyCreated)
def create_key(body: KeyCreate, db: SessionDep, _: AdminDep) -> KeyCreated:
    row, token = service.create_key(db=db, name=body.name, role=body.role)
    db.commit()
    return KeyCreated(id=row.id, name=row.name, role=row.role, key=token)


@router.get("", response_model=list[KeyOut])
def list_keys(db: SessionDep, _: AdminDep) -> list[KeyOut]:
    return [KeyOut.model_validate(k, from_attributes=True) for k in service.list_keys(db=db)]


@router.delete("/{key_id}", response_model=KeyOut)
def revoke_key(key_id: PathId, request: Request, db: SessionDep, _: AdminDep) -> KeyOut:
    row = service.revoke_key(db=db, key_id=key_id, cache=request.app.state.key_cache)
    db.commit()
    return KeyOut.model_validate(row, from_attributes=True)
