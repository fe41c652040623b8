"""Settings: the only reader of environment variables (prefix ``ROBOPCS_``)."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

from pydantic import Field, SecretStr
from pydantic_settings import BaseSettings, SettingsConfigDict


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="ROBOPCS_", extra="ignore")

    database_url: str | None = Field(
        default=None,
        description="SQLAlchemy URL; unset means the embedded SQLite file under data_dir",
    )
    data_dir: Path = Field(default=Path("data"), description="where the SQLite file lives")
    admin_key: SecretStr | None = Field(
        default=None, description="bootstrap admin API key (accepted in addition to stored keys)"
    )
    host: str = "127.0.0.1"
    port: int = 8000
    max_body_bytes: int = Field(
        default=32 * 1024 * 1024,
        description="requests with a larger body get 413; 100k CSV points fit in ~8 MB",
    )
    max_points_per_upload: int = 100_000
    log_level: str = "INFO"
    log_json: bool = True
    job_broker_url: str | None = Field(
        default=None,
        description=(
            "Redis URL of the job queue (Dramatiq), e.g. redis://127.0.0.1:6379/0; jobs then run "
            "in `robopcs worker` processes. Unset = an in-process executor, no broker"
        ),
    )
    job_namespace: str = Field(
        default="robopcs", description="prefix of every Redis key the job queue uses"
    )
    job_time_limit_s: float = Field(
        default=3600.0, gt=0, description="a broker job running longer is stopped and failed"
    )
    analysis_jobs_per_key: int = Field(
        default=2,
        ge=0,
        description="queued or running analysis jobs (TCP-uncertainty studies, calibration "
        "plans) one API key may have; more get 429 (code job_quota); 0 = no quota",
    )
    training_jobs_per_key: int = Field(
        default=16,
        ge=0,
        description="queued or running trainings (and, separately, identifications) one API "
        "key may have; more get 429 (code job_quota); 0 = no quota",
    )
    analysis_time_limit_s: float = Field(
        default=900.0,
        gt=0,
        description="an analysis job running longer is stopped at its next checkpoint (failed, "
        "nothing stored)",
    )
    rate_limit_per_s: float = Field(
        default=100.0,
        ge=0,
        description=(
            "sustained requests per second per API key on /compensate, /compensate/batch and "
            "the 840D exchange (token bucket per process, or shared through "
            "rate_limit_redis_url); 0 = off"
        ),
    )
    rate_limit_redis_url: str | None = Field(
        default=None,
        description="Redis URL (redis://host:port/db) to share the per-key rate limit across "
        "replicas (the limits library, keys under job_namespace); unset = each process counts "
        "its own. While Redis fails, the in-process bucket decides",
    )
    rate_limit_burst: int = Field(
        default=200, ge=1, description="token-bucket capacity: requests a key may send at once"
    )
    rate_limit_batch_items_per_token: int = Field(
        default=50,
        ge=1,
        le=1_000_000,
        description="a /compensate/batch of n poses takes ceil(n / this) tokens of the key's "
        "rate limit (one token is about one single /compensate's service time); charged once "
        "the batch is answered, below zero if need be",
    )
    key_cache_ttl_s: float = Field(
        default=30.0,
        gt=0,
        description="how long a verified key is trusted before the database is asked again "
        "(a revocation reaches the other replicas sooner, through key_revocation_poll_s); "
        "while the database is unreachable the last verification is kept",
    )
    key_revocation_poll_s: float = Field(
        default=0.5,
        gt=0,
        description="how often each process reads the keys' revocation epoch (a revoked key is "
        "refused on every replica within this time); while the database is down the verified "
        "keys keep working",
    )
    audit_spool_dir: Path | None = Field(
        default=None,
        description="local directory of the audit spool files (one per process; a mounted "
        "volume in Docker); unset = `audit-spool` under data_dir",
    )
    audit_spool_max_bytes: int = Field(
        default=8 * 1024**3,
        ge=1024 * 1024,
        description="bound on the audit spool files a process holds through a database "
        "outage; beyond it the oldest entries are dropped (counted, logged). The default "
        "holds 24 h at 100 answers/s (about 1 kB an entry)",
    )
    audit_fsync_interval_s: float = Field(
        default=1.0,
        gt=0,
        description="the audit spool is fsynced this often (not per entry): a power loss "
        "loses at most this long of entries, a killed process none",
    )
    cors_origins: list[str] = Field(
        default=[],
        description="origins allowed by CORS (JSON list); empty = no CORS headers at all",
    )

    @property
    def sqlalchemy_url(self) -> str:
        if self.database_url:
            return self.database_url
        return f"sqlite:///{(self.data_dir / 'robopcs.db').resolve()}"

    @property
    def audit_spool_path(self) -> Path:
        return self.audit_spool_dir or self.data_dir / "audit-spool"

    @property
    def is_sqlite(self) -> bool:
        return self.sqlalchemy_url.startswith("sqlite")


@lru_cache
def get_settings() -> Settings:
    return Settings()
