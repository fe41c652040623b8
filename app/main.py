"""Application factory: ``create_app()`` wires settings, database, routers and middleware."""

from __future__ import annotations

import logging
import threading
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any

from fastapi import FastAPI
from fastapi.middleware.cors import CORSMiddleware
from fastapi.openapi.utils import get_openapi
from fastapi_offline import FastAPIOffline

from app import __version__
from app.api import errors, ratelimit
from app.api.jsonguard import JsonGuardMiddleware
from app.api.operation_ids import operation_id
from app.api.routes import (
    analysis,
    calibration,
    campaigns,
    compensation,
    health,
    imports,
    keys,
    kinematics,
    models,
    pcs,
    robots,
    ui,
)
from app.config import Settings, get_settings
from app.db.session import make_engine, make_sessionmaker
from app.observability import (
    BodySizeLimitMiddleware,
    ObservabilityMiddleware,
    configure_logging,
    url_secrets,
)
from app.schemas.campaigns import MeasurementUpload
from app.schemas.common import Problem
from app.services.audit import AuditSpool
from app.services.engine import CompensationEngine
from app.services.jobs import make_job_runner
from app.services.keys import KeyCache, RevocationWatcher, hash_key

log = logging.getLogger("robopcs")

DESCRIPTION = """Position compensation for industrial robots.

Lengths in mm, angles in degrees, poses `{x, y, z, a, b, c}` with KUKA A, B, C =
intrinsic Z-Y'-X''. Every `/api/v1` route needs an `X-API-Key` header. Errors are
`application/problem+json` (RFC 9457).
"""


HOT_ROUTERS = (compensation, pcs)
"""Matched first (see create_app): what a controller calls in a loop."""
ROUTERS = (*HOT_ROUTERS, health, keys, robots, kinematics, calibration, campaigns, imports,
           models, analysis, ui)  # fmt: skip


def _warm_up(state: Any) -> None:
    from app.compensation.warmup import warm_up_kernels

    log.info("compiled kernels ready in %.2f s", warm_up_kernels())
    # from now on the engine answers on the event loop: before, a kernel still compiling
    # would have held the loop, so it used a worker thread
    state.kernels_warm = True
    state.compensation.kernels_warm = True
    from app.compensation import uncertainty

    uncertainty.prepare()  # after the kernels: the first /compensate does not wait for it


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or get_settings()
    admin_key = settings.admin_key.get_secret_value() if settings.admin_key else None
    configure_logging(
        settings.log_level,
        settings.log_json,
        secrets=[
            admin_key or "",
            *url_secrets(
                settings.database_url, settings.job_broker_url, settings.rate_limit_redis_url
            ),
        ],
    )
    engine = make_engine(settings.sqlalchemy_url)

    @asynccontextmanager
    async def lifespan(_: FastAPI) -> AsyncIterator[None]:
        app.state.audit.start()
        app.state.revocations.start()
        # Compiled kernels load from numba's cache (or compile on a fresh install) in a
        # thread: the service listens at once, a first /compensate waits for them.
        threading.Thread(
            target=_warm_up, args=(app.state,), name="robopcs-warm-up", daemon=True
        ).start()
        yield
        app.state.revocations.stop()
        app.state.audit.stop()
        app.state.jobs.shutdown()
        engine.dispose()

    app = FastAPIOffline(
        title="robopcs",
        version=__version__,
        description=DESCRIPTION,
        lifespan=lifespan,
        responses=errors.PROBLEM_RESPONSES,
        generate_unique_id_function=operation_id,
    )
    app.state.settings = settings
    app.state.engine = engine
    app.state.sessionmaker = make_sessionmaker(engine)
    app.state.key_cache = KeyCache(ttl_s=settings.key_cache_ttl_s)
    app.state.revocations = RevocationWatcher(
        app.state.sessionmaker, app.state.key_cache, settings.key_revocation_poll_s
    )
    app.state.jobs = make_job_runner(settings)
    app.state.audit = AuditSpool.from_settings(app.state.sessionmaker, settings)
    # the one compensation engine (services/engine.py): every compensating route calls it
    app.state.compensation = CompensationEngine(app.state.sessionmaker, app.state.audit)
    app.state.model_cache = app.state.compensation.cache
    app.state.kernels_warm = False  # set by _warm_up once the compiled kernels are loaded
    app.state.bootstrap_key_hash = (
        hash_key(settings.admin_key.get_secret_value()) if settings.admin_key else None
    )

    errors.install(app)
    # FastAPI matches a request against the routes one by one (~3 us each): the routers a
    # controller calls in a loop (/compensate, the 840D exchange) come first. No other
    # router's route matches their paths, so the order changes only the time spent (and the
    # order of the OpenAPI document).
    for module in ROUTERS:
        app.include_router(module.router)

    app.add_middleware(JsonGuardMiddleware)  # inside the size limit: sees at most max_body_bytes
    app.add_middleware(BodySizeLimitMiddleware, max_bytes=settings.max_body_bytes)
    ratelimit.install(
        app,
        rate_per_s=settings.rate_limit_per_s,
        burst=settings.rate_limit_burst,
        redis_url=settings.rate_limit_redis_url,
        namespace=settings.job_namespace,
        batch_items_per_token=settings.rate_limit_batch_items_per_token,
    )
    if settings.cors_origins:  # CORS is off unless origins are configured
        app.add_middleware(
            CORSMiddleware,
            allow_origins=settings.cors_origins,
            allow_methods=["*"],
            allow_headers=["X-API-Key", "Content-Type"],
        )
    app.add_middleware(ObservabilityMiddleware)
    _customise_openapi(app)
    return app


def _customise_openapi(app: FastAPI) -> None:
    """Register schemas used only in ``openapi_extra`` bodies and problem responses."""

    def openapi() -> dict[str, Any]:
        if app.openapi_schema:
            return app.openapi_schema
        schema = get_openapi(
            title=app.title,
            version=app.version,
            description=app.description,
            routes=app.routes,
        )
        components = schema.setdefault("components", {}).setdefault("schemas", {})
        for model in (Problem, MeasurementUpload):
            js = model.model_json_schema(ref_template="#/components/schemas/{model}")
            for name, sub in js.pop("$defs", {}).items():
                components.setdefault(name, sub)
            components[model.__name__] = js
        app.openapi_schema = schema
        return schema

    app.openapi = openapi  # type: ignore[method-assign]


def __getattr__(name: str) -> Any:
    # ``uvicorn app.main:app`` builds the app lazily, so importing this module has no effects
    if name == "app":
        return create_app()
    raise AttributeError(name)
